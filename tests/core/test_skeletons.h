// Hand-built skeletons and shapes for core tests (independent of any file reader).
#pragma once

#include <string>
#include <vector>

#include "core/hand_map.h"
#include "core/mesh.h"
#include "core/motion.h"
#include "core/skeleton.h"

namespace fingersynth::testing {

// A body root with one or two HumanIK-named hands ("<prefix>LeftHand", "<prefix>LeftHandIndex1..3",
// …), flat at rest: fingers along +x (left) / −x (right), palms facing −y, thumbs on the +z side.
// Every joint has three rotation channels (Z X Y); the root also has three position channels.
// Units: metres.
inline Skeleton MakeHandsSkeleton(const std::string& prefix = "", bool tips = false,
                                  bool metacarpals = false, bool left = true, bool right = true) {
  std::vector<Joint> joints;
  auto add = [&](const std::string& name, int parent, Vec3 offset, bool position = false) {
    Joint j;
    j.name = name;
    j.parent = parent;
    j.offset = offset;
    if (position) {
      j.channels = {ChannelType::kXposition, ChannelType::kYposition, ChannelType::kZposition};
    }
    j.channels.insert(j.channels.end(),
                      {ChannelType::kZrotation, ChannelType::kXrotation, ChannelType::kYrotation});
    joints.push_back(j);
    return static_cast<int>(joints.size()) - 1;
  };
  const int root = add(prefix + "Hips", -1, Vec3(0, 1.0, 0), true);
  const char* fingers[] = {"Thumb", "Index", "Middle", "Ring", "Pinky"};
  // Base offsets from the wrist (left hand, +x forward, +z radial), and bone lengths.
  const Vec3 base[] = {{0.025, -0.01, 0.03},
                       {0.09, 0, 0.025},
                       {0.095, 0, 0.005},
                       {0.09, 0, -0.015},
                       {0.08, 0, -0.033}};
  const double bones[5][3] = {{0.035, 0.032, 0.028},
                              {0.045, 0.026, 0.019},
                              {0.05, 0.03, 0.02},
                              {0.046, 0.028, 0.019},
                              {0.036, 0.021, 0.017}};
  for (int s = 0; s < 2; ++s) {
    if ((s == 0 && !left) || (s == 1 && !right)) continue;
    const std::string side = s == 0 ? "Left" : "Right";
    const double mx = s == 0 ? 1.0 : -1.0;
    const int wrist = add(prefix + side + "Hand", root, Vec3(mx * 0.6, 0.4, 0));
    for (int f = 0; f < 5; ++f) {
      Vec3 b = base[f];
      b.x() *= mx;
      int parent = wrist;
      if (metacarpals && f > 0) {
        parent = add(prefix + side + "InHand" + fingers[f], wrist, b * 0.4);
        b *= 0.6;
      }
      Vec3 dir = f == 0 ? Vec3(mx * 0.7, 0, 0.7).normalized() : Vec3(mx, 0, 0);
      int j = add(prefix + side + "Hand" + fingers[f] + "1", parent, b);
      j = add(prefix + side + "Hand" + fingers[f] + "2", j, dir * bones[f][0]);
      j = add(prefix + side + "Hand" + fingers[f] + "3", j, dir * bones[f][1]);
      if (tips) {
        add(prefix + side + "Hand" + fingers[f] + "4", j, dir * bones[f][2]);
      } else {
        joints.back().end_site = dir * bones[f][2];
      }
    }
  }
  return Skeleton(std::move(joints));
}

// A motion of `frames` frames with every channel zero but the root position.
inline Motion MakeRestMotion(const Skeleton& sk, int frames = 1, double dt = 1.0 / 120) {
  Motion::ChannelMatrix ch = Motion::ChannelMatrix::Zero(frames, sk.num_channels());
  for (int t = 0; t < frames; ++t) {
    for (int c = 0; c < 3; ++c) ch(t, c) = sk.joint(0).offset[c];
  }
  return Motion(sk, dt, ch);
}

// A UV sphere (closed, outward faces) of radius r centred at c.
inline TriangleMesh MakeSphereMesh(double r, const Vec3& c = Vec3::Zero(), int stacks = 48,
                                   int slices = 96) {
  TriangleMesh m;
  m.source = "sphere";
  m.vertices.push_back(c + Vec3(0, 0, r));
  for (int i = 1; i < stacks; ++i) {
    const double th = kPi * i / stacks;
    for (int j = 0; j < slices; ++j) {
      const double ph = 2 * kPi * j / slices;
      m.vertices.push_back(
          c + r * Vec3(std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph), std::cos(th)));
    }
  }
  m.vertices.push_back(c + Vec3(0, 0, -r));
  const int south = static_cast<int>(m.vertices.size()) - 1;
  auto ring = [&](int i, int j) { return 1 + (i - 1) * slices + (j % slices); };
  for (int j = 0; j < slices; ++j) m.faces.emplace_back(0, ring(1, j), ring(1, j + 1));
  for (int i = 1; i + 1 < stacks; ++i) {
    for (int j = 0; j < slices; ++j) {
      m.faces.emplace_back(ring(i, j), ring(i + 1, j), ring(i + 1, j + 1));
      m.faces.emplace_back(ring(i, j), ring(i + 1, j + 1), ring(i, j + 1));
    }
  }
  for (int j = 0; j < slices; ++j)
    m.faces.emplace_back(south, ring(stacks - 1, j + 1), ring(stacks - 1, j));
  return m;
}

}  // namespace fingersynth::testing

namespace fingersynth::testing {

// An axis-aligned box (closed, outward faces).
inline TriangleMesh MakeBoxMesh(const Vec3& lo, const Vec3& hi) {
  TriangleMesh m;
  m.source = "box";
  for (int i = 0; i < 8; ++i) {
    m.vertices.emplace_back(i & 1 ? hi.x() : lo.x(), i & 2 ? hi.y() : lo.y(),
                            i & 4 ? hi.z() : lo.z());
  }
  const int quads[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4},
                           {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  for (const auto& q : quads) {
    m.faces.emplace_back(q[0], q[1], q[2]);
    m.faces.emplace_back(q[0], q[2], q[3]);
  }
  return m;
}

// A torus (closed, outward faces): the circle of radius R around `axis` through `c`, swept by a
// tube of radius r; `rings` × `sides` quads.
inline TriangleMesh MakeTorusMesh(double R, double r, const Vec3& c, const Vec3& axis,
                                  int rings = 96, int sides = 32) {
  TriangleMesh m;
  m.source = "torus";
  const Vec3 a = axis.normalized();
  const Vec3 e1 = a.unitOrthogonal(), e2 = a.cross(e1);
  for (int i = 0; i < rings; ++i) {
    const double u = 2 * kPi * i / rings;
    const Vec3 radial = std::cos(u) * e1 + std::sin(u) * e2;
    for (int j = 0; j < sides; ++j) {
      const double v = 2 * kPi * j / sides;
      m.vertices.push_back(c + (R + r * std::cos(v)) * radial + r * std::sin(v) * a);
    }
  }
  auto at = [&](int i, int j) { return (i % rings) * sides + (j % sides); };
  for (int i = 0; i < rings; ++i) {
    for (int j = 0; j < sides; ++j) {
      m.faces.emplace_back(at(i, j), at(i + 1, j), at(i + 1, j + 1));
      m.faces.emplace_back(at(i, j), at(i + 1, j + 1), at(i, j + 1));
    }
  }
  return m;
}

}  // namespace fingersynth::testing
