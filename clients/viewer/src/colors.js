// The colour contract. tests/viewer/screenshot.py checks screenshots against these
// hues (see README.md, "Colour contract"); change both together.

export const BACKGROUND = '#2b2b2b'; // plain dark grey, zero saturation
export const GRID_CENTER = '#5a5a5a';
export const GRID_LINES = '#404040';
export const BODY = '#b4b4b4'; // body bones and joints: grey, never counted as hand
export const PENETRATING = '#ff2020'; // capsule deeper than PENETRATION_THRESHOLD_M
export const PENETRATING_EMISSIVE = '#b00000';
export const COLLIDER = '#3cb371'; // green

// Hand colour per skeleton index: [0] synthesized, [1] captured.
export const HAND = ['#f0a040', '#40a0f0'];
// Darker shade of the same hue for the hand joint spheres.
export const HAND_JOINT = ['#b8701c', '#1c6cb8'];

// Timeline curve colours (outside the 3D view, so free of the contract).
export const CURVES = ['#ffd84a', '#d070ff', '#4ae0e0', '#ff7ab0', '#a0e060', '#ffffff'];

export const PENETRATION_THRESHOLD_M = 0.0005;
