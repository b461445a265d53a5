"""Hand detection by naming presets, as the C++ tools do it (core/hand_map.h, core/hand_map.cc).

    from fingersynth_client.hands import detect_hands
    maps = detect_hands(joints)          # joints: [{"name": ..., "parent": index or -1}, ...]
    maps["left"] == {"wrist": "mixamorig:LeftHand", "thumb": [...], "index": [...], "middle": [...],
                     "ring": [...], "pinky": [...], "tips": [5 names, "" = none], "preset": "mixamo"}

The joints are those read_bvh returns (parents before children). A map is the hand a
HandSpec of the fingersynth.v1 protocol needs (the server does not detect hands itself).

Presets (each tolerating a namespace prefix in front of every name: "mixamorig:", "Character1_",
"Armature|", "Bip001"): manipnet (one-hand files: the side comes from the caller), the HumanIK
family (reported as mixamo / perception_neuron / humanik), rokoko, unity_humanoid, vrm,
ue4_mannequin / ue5_mannequin, biped, daz_genesis, rigify, seg. The C++ structural rule (rigs no
preset names, found by the hierarchy's shape) is NOT implemented here: a skeleton only that rule
reads gets no hand from this module (find_hands reports "not_found" for it; the C++ tools would
find it): give an explicit hand map for such a rig.
"""
FINGERS = ("thumb", "index", "middle", "ring", "pinky")
SIDES = ("left", "right")
_HUMANIK_FINGERS = ("Thumb", "Index", "Middle", "Ring", "Pinky")


class HandDetectionError(ValueError):
    """A skeleton whose hands are ambiguous or contradictory (the C++ kRefused), or a ManipNet-style
    WRIST skeleton searched without a side."""


# ------------------------------------------------------------------------------------------------
# Names (the C++ NameTokens / SideOfName / IsWristName).

def name_tokens(s):
    """Lower-case tokens: split at non-alphanumerics, lower→upper changes, letter↔digit changes
    and before the last capital of a capital run ("LHand" → ["l", "hand"])."""
    tokens, cur = [], ""
    for i, c in enumerate(s):
        if not (c.isascii() and c.isalnum()):
            if cur:
                tokens.append(cur)
            cur = ""
            continue
        if cur:
            p = s[i - 1]
            boundary = ((p.islower() and c.isupper()) or (p.isdigit() != c.isdigit()) or
                        (p.isupper() and c.isupper() and i + 1 < len(s) and s[i + 1].islower()))
            if boundary:
                tokens.append(cur)
                cur = ""
        cur += c.lower()
    if cur:
        tokens.append(cur)
    return tokens


def side_of_name(name):
    t = set(name_tokens(name))
    left = bool(t & {"left", "l", "lf", "lft"})
    right = bool(t & {"right", "r", "rt", "rgt"})
    if left == right:
        return None
    return "left" if left else "right"


_NOT_WRIST = {"thumb", "index", "middle", "mid", "ring", "pinky", "little", "finger", "carpal",
              "metacarpal", "palm", "ik", "fk", "ctrl", "control", "pole", "target", "twist", "end",
              "tip", "nub", "weapon", "prop"}


def is_wrist_name(name, side):
    t = set(name_tokens(name))
    if not t & {"hand", "wrist"}:
        return False
    if t & _NOT_WRIST:
        return False
    return side_of_name(name) == side


# ------------------------------------------------------------------------------------------------
# Skeleton helpers.

class _Skeleton:
    def __init__(self, joints):
        self.names = [j["name"] for j in joints]
        self.parents = [int(j["parent"]) for j in joints]
        self.index = {}
        for i, n in enumerate(self.names):
            self.index.setdefault(n, i)
        self.children = [[] for _ in joints]
        for i, p in enumerate(self.parents):
            if p >= 0:
                self.children[p].append(i)

    def find(self, name):
        return self.index.get(name, -1)

    def is_ancestor(self, a, j):
        j = self.parents[j]
        while j >= 0:
            if j == a:
                return True
            j = self.parents[j]
        return False


# ------------------------------------------------------------------------------------------------
# Presets (the C++ PresetSpec, ManipNetSpec, SidedSpecs).

def _spec(preset, wrist, chains, required=(3, 3, 3, 3, 3), tips=("",) * 5, palm=(),
          preset_with_palm="", any_prefix=True):
    return {"preset": preset, "wrist": wrist, "chains": [list(c) for c in chains],
            "required": list(required), "tips": list(tips), "palm": list(palm),
            "preset_with_palm": preset_with_palm, "any_prefix": any_prefix}


def _manipnet_spec():
    chains = [["THUMB_CMC_FE", "THUMB_CMC_AA", "THUMB_MCP_FE", "THUMB_IP_FE"]]
    for n in ("INDEX", "MIDDLE", "RING", "PINKY"):
        chains.append([n + "_MCP", n + "_PIP_FE", n + "_DIP_FE"])
    return _spec("manipnet", "WRIST", chains, required=(4, 3, 3, 3, 3), any_prefix=False)


def _sided_specs(side):
    left = side == "left"
    S = "Left" if left else "Right"
    s = "l" if left else "r"
    S1 = "L" if left else "R"
    specs = []
    # HumanIK family (refined to mixamo / perception_neuron in _apply_spec).
    chains, tips, palm = [], [], []
    for f in _HUMANIK_FINGERS:
        base = S + "Hand" + f
        chains.append([base + "1", base + "2", base + "3"])
        tips.append(base + "4")
        palm.append(S + "InHand" + f)
    specs.append(_spec("humanik", S + "Hand", chains, tips=tips, palm=palm,
                       preset_with_palm="perception_neuron"))
    # Rokoko's Finger1..5 skeleton.
    chains, tips, palm = [], [], []
    for f in range(5):
        base = S + "Finger" + str(f + 1)
        chains.append([base + "Metacarpal", base + "Proximal", base + "Distal"] if f == 0 else
                      [base + "Proximal", base + "Medial", base + "Distal"])
        tips.append(base + "Tip")
        if f > 0:
            palm.append(base + "Metacarpal")
    specs.append(_spec("rokoko", S + "Hand", chains, tips=tips, palm=palm))
    # Unity humanoid (HumanTrait names with spaces, HumanBodyBones without), VRM 1.0.
    unity = ("Thumb", "Index", "Middle", "Ring", "Little")
    for sep in (" ", ""):
        chains = []
        for f in unity:
            base = S + sep + f + sep
            chains.append([base + "Proximal", base + "Intermediate", base + "Distal"])
        specs.append(_spec("unity_humanoid", S + "Hand", chains))
    lower = "left" if left else "right"
    chains = []
    for i, f in enumerate(unity):
        base = lower + f
        chains.append([base + "Metacarpal", base + "Proximal", base + "Distal"] if i == 0 else
                      [base + "Proximal", base + "Intermediate", base + "Distal"])
    specs.append(_spec("vrm", lower + "Hand", chains))
    # UE4 / UE5 mannequin.
    chains, tips, palm = [], [], []
    for i, f in enumerate(FINGERS):
        chains.append([f + "_01_" + s, f + "_02_" + s, f + "_03_" + s])
        tips.append(f + "_04_leaf_" + s)
        if i > 0:
            palm.append(f + "_metacarpal_" + s)
    specs.append(_spec("ue4_mannequin", "hand_" + s, chains, tips=tips, palm=palm,
                       preset_with_palm="ue5_mannequin"))
    # 3ds Max Biped, with spaces or underscores.
    for sep in (" ", "_"):
        pre = sep + S1 + sep
        chains, tips = [], []
        for f in range(5):
            base = pre + "Finger" + str(f)
            chains.append([base, base + "1", base + "2"])
            tips.append(base + "Nub")
        specs.append(_spec("biped", pre + "Hand", chains, required=(2, 2, 2, 2, 2), tips=tips))
    # Daz Genesis.
    chains = [[s + f + "1", s + f + "2", s + f + "3"] for f in ("Thumb", "Index", "Mid", "Ring", "Pinky")]
    specs.append(_spec("daz_genesis", s + "Hand", chains, palm=[s + "Carpal" + str(c) for c in range(1, 5)]))
    # Blender Rigify deform bones.
    chains = []
    for f in ("thumb", "f_index", "f_middle", "f_ring", "f_pinky"):
        base = "DEF-" + f + ".0"
        chains.append([base + "1." + S1, base + "2." + S1, base + "3." + S1])
    specs.append(_spec("rigify", "DEF-hand." + S1, chains,
                       palm=["DEF-palm.0" + str(c) + "." + S1 for c in range(1, 5)]))
    # SEG-style numbered fingers.
    for wrist in ("Wrist", "Hand"):
        for zero in ("", "0"):
            chains = []
            for f in range(5):
                base = S + "Finger" + str(f)
                chains.append([base + zero, base + "1", base + "2"])
            specs.append(_spec("seg", S + wrist, chains))
    return specs


def _apply_spec(spec, prefix, side, sk):
    m = {"side": side, "preset": spec["preset"], "wrist": prefix + spec["wrist"],
         "fingers": [[] for _ in FINGERS], "tips": [""] * 5}
    missing, finger_joints = [], 0
    if sk.find(m["wrist"]) < 0:
        missing.append(m["wrist"])
    for f in range(5):
        chain = m["fingers"][f]
        for i, n in enumerate(spec["chains"][f]):
            name = prefix + n
            exists = sk.find(name) >= 0
            if exists:
                finger_joints += 1
            if i < spec["required"][f]:
                chain.append(name)
                if not exists:
                    missing.append(name)
            elif exists and len(chain) == i:
                chain.append(name)  # an optional joint continuing the chain
        if spec["tips"][f] and chain:
            t = sk.find(prefix + spec["tips"][f])
            last = sk.find(chain[-1])
            if t >= 0 and last >= 0 and sk.parents[t] == last:
                m["tips"][f] = prefix + spec["tips"][f]
    if spec["preset_with_palm"] and any(sk.find(prefix + p) >= 0 for p in spec["palm"]):
        m["preset"] = spec["preset_with_palm"]
    if spec["preset"] == "humanik" and prefix.startswith("mixamorig"):
        m["preset"] = "mixamo"
    return m, missing, finger_joints


def _prefixes(sk, suffix):
    return sorted({n[:len(n) - len(suffix)] for n in sk.names if n.endswith(suffix)})


def _search_presets(sk, side, manipnet):
    specs = _sided_specs(side)
    if manipnet:
        specs.insert(0, _manipnet_spec())
    complete, partial, wrists = [], [], []
    for spec in specs:
        for prefix in (_prefixes(sk, spec["wrist"]) if spec["any_prefix"] else [""]):
            m, missing, finger_joints = _apply_spec(spec, prefix, side, sk)
            if sk.find(m["wrist"]) < 0:
                continue
            wrists.append((m["wrist"], m["preset"]))
            if not missing:
                if not any(c["wrist"] == m["wrist"] and c["fingers"] == m["fingers"] for c in complete):
                    complete.append(m)
            elif finger_joints > 0:
                partial.append((m, missing))
    return complete, partial, wrists


def _resolve_problems(m, sk):
    """The C++ ResolveHandMap's checks: every joint exists, chains parent-linked with 2–5 joints,
    below the wrist, tips children of the last joint, no joint used twice."""
    problems = []
    wrist = sk.find(m["wrist"])
    if wrist < 0:
        return [f"joint {m['wrist']} not in the skeleton"]
    used = {wrist}
    for f, names in enumerate(m["fingers"]):
        fname = FINGERS[f]
        if not 2 <= len(names) <= 5:
            problems.append(f"{fname}: a chain needs 2 to 5 joints, has {len(names)}")
            continue
        idx = []
        for i, n in enumerate(names):
            j = sk.find(n)
            if j < 0:
                problems.append(f"{fname}: joint {n} not in the skeleton")
                break
            if j in used:
                problems.append(f"{fname}: joint {n} used twice")
            used.add(j)
            if i > 0 and sk.parents[j] != idx[-1]:
                problems.append(f"{fname}: {n} is not a child of {names[i - 1]}")
            idx.append(j)
        else:
            if idx[0] == wrist or not sk.is_ancestor(wrist, idx[0]):
                problems.append(f"{fname}: {names[0]} does not hang below the wrist {m['wrist']}")
            tip = m["tips"][f]
            if tip:
                t = sk.find(tip)
                if t < 0 or sk.parents[t] != idx[-1]:
                    problems.append(f"{fname}: tip {tip} is not a child of {names[-1]}")
    return problems


def _finger_chains(sk, wrist):
    """Runs of two or more joints below the wrist (the C++ AnalyzeRuns): (chains, stubs)."""
    chains, stubs = 0, 0

    def collect(first, out):
        run = [first]
        x = first
        while True:
            kids = sk.children[x]
            if not kids:
                break
            inner = [c for c in kids if sk.children[c]]
            if not inner:
                if len(kids) != 1:
                    break
                x = kids[0]
            elif len(inner) == 1:
                x = inner[0]
            else:
                for c in kids:
                    collect(c, out)
                return
            run.append(x)
        out.append(run)

    for c in sk.children[wrist]:
        runs = []
        collect(c, runs)
        for r in runs:
            if len(r) >= 2:
                chains += 1
            else:
                stubs += 1
    return chains, stubs


def _public_map(m):
    out = {"wrist": m["wrist"]}
    for f, name in enumerate(FINGERS):
        out[name] = list(m["fingers"][f])
    out["tips"] = list(m["tips"])
    out["preset"] = m["preset"]
    return out


def find_hand(joints, side, side_in_names=True, _sk=None):
    """One side's search: {"side", "outcome": found / wrist_only / not_found / refused, "rule",
    "wrist", "map" (found), "reason", "finger_chains"}. side_in_names False: a one-hand file
    whose names carry no side (ManipNet): the ManipNet preset is tried first, for `side`."""
    if side not in SIDES:
        raise ValueError(f"side must be left or right, not {side!r}")
    sk = _sk or _Skeleton(joints)
    r = {"side": side, "outcome": "not_found", "rule": "", "wrist": "", "map": None, "reason": "",
         "finger_chains": 0}
    complete, partial, wrists = _search_presets(sk, side, not side_in_names)
    if len(complete) > 1:
        r.update(outcome="refused", rule=complete[0]["preset"],
                 reason=f"ambiguous {side} hand: several presets match (" +
                 ", ".join(f"{c['wrist']} ({c['preset']})" for c in complete) +
                 "); give an explicit hand map")
        return r
    if complete:
        m = complete[0]
        r.update(rule=m["preset"], wrist=m["wrist"])
        problems = _resolve_problems(m, sk)
        if problems:
            r.update(outcome="refused",
                     reason=f"hand map ({m['preset']}, {side}): " + "; ".join(problems))
            return r
        r.update(outcome="found", map=_public_map(m), finger_chains=5,
                 reason=f"named by the {m['preset']} convention")
        return r
    notes = ("presets: " + "; ".join(f"{m['preset']} (wrist {m['wrist']}) lacks {', '.join(miss)}"
                                     for m, miss in partial)
             if partial else f"presets: none names a {side} hand")
    # (The C++ structural rule would run here.)
    cands = [(sk.find(n), p) for n, p in wrists]
    if not cands:
        cands = [(j, "name") for j, n in enumerate(sk.names) if is_wrist_name(n, side)]
    best, best_count, best_rule = -1, -1, ""
    for j, rule in cands:
        n = sum(1 for k in range(j + 1, len(sk.names)) if sk.is_ancestor(j, k))
        if n > best_count:
            best, best_count, best_rule = j, n, rule
    if best >= 0:
        chains, _ = _finger_chains(sk, best)
        r.update(wrist=sk.names[best], rule=best_rule, finger_chains=chains)
        if chains < 5:
            r.update(outcome="wrist_only",
                     reason=f"wrist only: {sk.names[best]} has {chains} finger chains of two or "
                     f"more joints, a hand needs five; {notes}")
        else:
            r.update(outcome="refused",
                     reason=f"incomplete {side} hand at {sk.names[best]} ({chains} chains): "
                     f"{notes}; give an explicit hand map")
        return r
    r["reason"] = notes
    return r


def find_hands(joints, single_hand_side=None):
    """Both sides' searches, [left, right] (the C++ FindHands). single_hand_side: a one-hand file
    (ManipNet's WRIST …): only that side is searched, its names carrying no side."""
    sk = _Skeleton(joints)
    out = []
    for side in SIDES:
        if single_hand_side and single_hand_side != side:
            out.append({"side": side, "outcome": "not_found", "rule": "", "wrist": "", "map": None,
                        "finger_chains": 0,
                        "reason": f"not searched: a one-hand file holding the {single_hand_side} hand"})
            continue
        out.append(find_hand(joints, side, side_in_names=not single_hand_side, _sk=sk))
    return out


def detect_hands(joints, single_hand_side=None):
    """The hands of a skeleton: {side: map} for every side found (possibly empty). Raises
    HandDetectionError when a side is refused (ambiguous presets, a broken hierarchy), when both
    sides are one joint, or for a ManipNet-style WRIST skeleton without single_hand_side."""
    sk = _Skeleton(joints)
    if single_hand_side is None and sk.find("WRIST") >= 0:
        raise HandDetectionError("the skeleton has a ManipNet-style WRIST joint, whose name carries "
                                 "no side: give the hand's side (single_hand_side)")
    maps = {}
    for s in find_hands(joints, single_hand_side):
        if s["outcome"] == "found":
            maps[s["side"]] = s["map"]
        elif s["outcome"] == "refused":
            raise HandDetectionError(f"{s['side']} hand: {s['reason']}")
    if len(maps) == 2 and maps["left"]["wrist"] == maps["right"]["wrist"]:
        raise HandDetectionError(f"the left and right hands are one joint ({maps['left']['wrist']}); "
                                 "give explicit hand maps")
    return maps
