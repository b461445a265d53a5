#!/usr/bin/python3
"""Seed files for the fuzz targets (scripts/fuzz.sh, fuzz/README.md), from real files.

  fuzz_seeds.py bvh SRC.bvh OUT [--frames N] [--begin B]
                                               SRC cut to N frames from frame B (default 30, 0)
  fuzz_seeds.py cut-demo DEMO_DIR OUT_DIR TAKE --frames B:E --classes C,... [--no-grid]
                                               a one-take capture for a small database: TAKE of
                                               the demo session in DEMO_DIR cut to frames [B, E),
                                               only its colliders of the classes C (and the
                                               catalog only those), no annotations; --no-grid:
                                               no distance grids for the canonical meshes
  fuzz_seeds.py prefix BYTE SRC OUT            OUT = one selector byte, then SRC's bytes
  fuzz_seeds.py mesh SRC.obj OUT_DIR           the OBJ as fuzz_mesh seeds of every format: OBJ
                                               (selector 0), OFF (1), STL ASCII and binary (2),
                                               PLY ASCII and binary little-endian (3)
  fuzz_seeds.py mutate SRC OUT_DIR [--copies N] N copies of SRC with a few bytes changed (fixed
                                               seed), and one cut in half
"""
import argparse
import json
import os
import random
import shutil
import struct
import sys


def cut_bvh(src, out, frames, begin=0):
    with open(src, 'rb') as f:
        lines = f.read().split(b'\n')
    try:
        motion = next(i for i, l in enumerate(lines) if l.strip().upper() == b'MOTION')
    except StopIteration:
        sys.exit(f'{src}: no MOTION line')
    head = lines[:motion + 1]
    rest = [l for l in lines[motion + 1:]]
    count_line, time_line, values = rest[0], rest[1], [l for l in rest[2:] if l.strip()]
    if not count_line.strip().upper().startswith(b'FRAMES'):
        sys.exit(f'{src}: no Frames: line after MOTION')
    values = values[begin:begin + frames]
    with open(out, 'wb') as f:
        f.write(b'\n'.join(head + [b'Frames: %d' % len(values), time_line] + values) + b'\n')


def cut_demo(demo, out, take, frames, classes, grid=True):
    begin, end = (int(x) for x in frames.split(':'))
    keep = set(classes.split(','))
    os.makedirs(os.path.join(out, 'takes'), exist_ok=True)
    os.makedirs(os.path.join(out, 'meshes'), exist_ok=True)
    with open(os.path.join(demo, 'takes', take + '.take.json')) as f:
        t = json.load(f)
    t.pop('annotations', None)
    t['colliders'] = [c for c in t['colliders'] if c['class'] in keep]
    files = [m['file'] for m in t['motions']]
    files += [c['pose']['file'] for c in t['colliders'] if c['pose']['type'] == 'track']
    for name in files:
        cut_bvh(os.path.join(demo, 'takes', name), os.path.join(out, 'takes', name), end - begin,
                begin)
    with open(os.path.join(out, 'takes', take + '.take.json'), 'w') as f:
        json.dump(t, f, indent=1)
    with open(os.path.join(demo, 'manifest.json')) as f:
        m = json.load(f)
    m['name'] = 'fuzz_seed'
    m['takes'] = [{'file': 'takes/' + take + '.take.json'}]
    m['classes'] = {k: v for k, v in m['classes'].items() if k in keep}
    if not grid:
        m.setdefault('build', {})['distance_grid'] = {'enabled': False}
    meshes = {c['mesh'] for c in t['colliders'] if 'mesh' in c}
    meshes = {os.path.normpath(os.path.join('takes', x)) for x in meshes}
    meshes |= {v['mesh'] for v in m['classes'].values()}
    for name in meshes:
        shutil.copy(os.path.join(demo, name), os.path.join(out, name))
    with open(os.path.join(out, 'manifest.json'), 'w') as f:
        json.dump(m, f, indent=1)


def prefix(byte, src, out):
    with open(src, 'rb') as f:
        data = f.read()
    with open(out, 'wb') as f:
        f.write(bytes([byte]) + data)


def read_obj(src):
    vertices, faces = [], []
    with open(src, 'r', errors='replace') as f:
        for line in f:
            t = line.split()
            if not t:
                continue
            if t[0] == 'v':
                vertices.append(tuple(float(x) for x in t[1:4]))
            elif t[0] == 'f':
                idx = []
                for tok in t[1:]:
                    i = int(tok.split('/')[0])
                    idx.append(i - 1 if i > 0 else len(vertices) + i)
                for k in range(1, len(idx) - 1):
                    faces.append((idx[0], idx[k], idx[k + 1]))
    return vertices, faces


def mesh(src, out_dir):
    stem = os.path.join(out_dir, os.path.splitext(os.path.basename(src))[0])
    prefix(0, src, stem + '_obj')
    v, f = read_obj(src)
    off = ['OFF', f'{len(v)} {len(f)} 0']
    off += [f'{x!r} {y!r} {z!r}' for x, y, z in v]
    off += [f'3 {a} {b} {c}' for a, b, c in f]
    with open(stem + '_off', 'wb') as o:
        o.write(b'\x01' + ('\n'.join(off) + '\n').encode())

    def normal(a, b, c):
        u = [v[b][i] - v[a][i] for i in range(3)]
        w = [v[c][i] - v[a][i] for i in range(3)]
        return (u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0])

    stl = ['solid seed']
    for a, b, c in f:
        n = normal(a, b, c)
        stl += [f'facet normal {n[0]!r} {n[1]!r} {n[2]!r}', 'outer loop']
        stl += [f'vertex {v[i][0]!r} {v[i][1]!r} {v[i][2]!r}' for i in (a, b, c)]
        stl += ['endloop', 'endfacet']
    stl += ['endsolid seed']
    with open(stem + '_stl_ascii', 'wb') as o:
        o.write(b'\x02' + ('\n'.join(stl) + '\n').encode())
    binary = bytearray(b'seed'.ljust(80, b' ') + struct.pack('<I', len(f)))
    for a, b, c in f:
        binary += struct.pack('<3f', *normal(a, b, c))
        for i in (a, b, c):
            binary += struct.pack('<3f', *v[i])
        binary += struct.pack('<H', 0)
    with open(stem + '_stl_binary', 'wb') as o:
        o.write(b'\x02' + bytes(binary))
    header = ['ply', 'format ascii 1.0', f'element vertex {len(v)}', 'property float x',
              'property float y', 'property float z', f'element face {len(f)}',
              'property list uchar int vertex_indices', 'end_header']
    body = [f'{x!r} {y!r} {z!r}' for x, y, z in v] + [f'3 {a} {b} {c}' for a, b, c in f]
    with open(stem + '_ply_ascii', 'wb') as o:
        o.write(b'\x03' + ('\n'.join(header + body) + '\n').encode())
    header[1] = 'format binary_little_endian 1.0'
    data = bytearray(('\n'.join(header) + '\n').encode())
    for p in v:
        data += struct.pack('<3f', *p)
    for t in f:
        data += struct.pack('<B3i', 3, *t)
    with open(stem + '_ply_binary', 'wb') as o:
        o.write(b'\x03' + bytes(data))


def mutate(src, out_dir, copies):
    with open(src, 'rb') as f:
        data = f.read()
    stem = os.path.join(out_dir, os.path.basename(src))
    rng = random.Random(20261221)
    for c in range(copies):
        b = bytearray(data)
        for _ in range(1 + c % 4):
            # Half of the changes in the first 4 KiB (superblock, root group, headers).
            i = rng.randrange(min(len(b), 4096)) if rng.random() < 0.5 else rng.randrange(len(b))
            b[i] = rng.randrange(256)
        with open(f'{stem}.mut{c}', 'wb') as f:
            f.write(bytes(b))
    with open(f'{stem}.half', 'wb') as f:
        f.write(data[:len(data) // 2])


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    sub = p.add_subparsers(dest='cmd', required=True)
    b = sub.add_parser('bvh')
    b.add_argument('src')
    b.add_argument('out')
    b.add_argument('--frames', type=int, default=30)
    b.add_argument('--begin', type=int, default=0)
    c = sub.add_parser('cut-demo')
    c.add_argument('demo')
    c.add_argument('out')
    c.add_argument('take')
    c.add_argument('--frames', required=True)
    c.add_argument('--classes', required=True)
    c.add_argument('--no-grid', action='store_true')
    x = sub.add_parser('prefix')
    x.add_argument('byte', type=int)
    x.add_argument('src')
    x.add_argument('out')
    m = sub.add_parser('mesh')
    m.add_argument('src')
    m.add_argument('out_dir')
    u = sub.add_parser('mutate')
    u.add_argument('src')
    u.add_argument('out_dir')
    u.add_argument('--copies', type=int, default=8)
    a = p.parse_args()
    if a.cmd == 'bvh':
        cut_bvh(a.src, a.out, a.frames, a.begin)
    elif a.cmd == 'cut-demo':
        cut_demo(a.demo, a.out, a.take, a.frames, a.classes, not a.no_grid)
    elif a.cmd == 'prefix':
        prefix(a.byte, a.src, a.out)
    elif a.cmd == 'mesh':
        mesh(a.src, a.out_dir)
    else:
        mutate(a.src, a.out_dir, a.copies)


if __name__ == '__main__':
    main()
