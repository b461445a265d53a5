"""Double-precision 3 × 3 rotation helpers (mathutils works in single precision).

Matrices are lists of 3 rows; vectors lists of 3. Euler orders are BVH channel orders: "ZXY" is
"Zrotation Xrotation Yrotation", M = Rz · Rx · Ry (column vectors), angles in radians here.
"""
import math

# Blender's BVH importer turns the armature from the file's Y-up (forward -Z) into Blender's Z-up
# (forward Y): p_blender = C · p_bvh. C_INV takes armature space back to the BVH frame.
C_TO_BLENDER = [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]
C_INV = [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]
IDENTITY = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
_AXIS = {"X": 0, "Y": 1, "Z": 2}


def mul(a, b):
    return [[a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j] for j in range(3)]
            for i in range(3)]


def mulv(a, v):
    return [a[i][0] * v[0] + a[i][1] * v[1] + a[i][2] * v[2] for i in range(3)]


def transpose(a):
    return [[a[j][i] for j in range(3)] for i in range(3)]


def inverse(a):
    """The exact (double) inverse of a 3 × 3 matrix."""
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = a
    c00 = a11 * a22 - a12 * a21
    c01 = a12 * a20 - a10 * a22
    c02 = a10 * a21 - a11 * a20
    det = a00 * c00 + a01 * c01 + a02 * c02
    if det == 0:
        raise ValueError("singular matrix")
    inv = [[c00, a02 * a21 - a01 * a22, a01 * a12 - a02 * a11],
           [c01, a00 * a22 - a02 * a20, a02 * a10 - a00 * a12],
           [c02, a01 * a20 - a00 * a21, a00 * a11 - a01 * a10]]
    return [[x / det for x in row] for row in inv]


def axis_rot(axis, angle):
    c, s = math.cos(angle), math.sin(angle)
    if axis == 0:
        return [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]
    if axis == 1:
        return [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]
    return [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]


def euler_to_matrix(order, angles):
    """order: BVH channel order ("ZXY"); angles (radians) in that order: M = R0 · R1 · R2."""
    m = axis_rot(_AXIS[order[0]], angles[0])
    m = mul(m, axis_rot(_AXIS[order[1]], angles[1]))
    return mul(m, axis_rot(_AXIS[order[2]], angles[2]))


def blender_euler_to_matrix(mode, xyz):
    """A Blender Euler (rotation_mode "XYZ" … , angles x, y, z): mode "XYZ" rotates about X first,
    M = Rz · Ry · Rx."""
    order = mode[::-1]
    return euler_to_matrix(order, [xyz[_AXIS[a]] for a in order])


def matrix_to_euler(order, m):
    """Angles (radians) in BVH channel order with euler_to_matrix(order, angles) == m (a
    rotation, possibly off orthonormal by rounding)."""
    i, j, k = (_AXIS[a] for a in order)
    s = 1.0 if (j - i) % 3 == 1 else -1.0  # cyclic order (XYZ, YZX, ZXY) or not
    sy = max(-1.0, min(1.0, s * m[i][k]))
    t2 = math.asin(sy)
    if abs(sy) < 1.0 - 1e-12:
        t1 = math.atan2(-s * m[j][k], m[k][k])
        t3 = math.atan2(-s * m[i][j], m[i][i])
    else:  # gimbal lock: the first angle carries it all
        t3 = 0.0
        t1 = math.atan2(s * m[k][j], m[j][j])
    return [t1, t2, t3]


def quat_to_matrix(q):
    w, x, y, z = q
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if n == 0:
        return [row[:] for row in IDENTITY]
    w, x, y, z = w / n, x / n, y / n, z / n
    return [[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]]


def matrix_to_quat(m):
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method)."""
    tr = m[0][0] + m[1][1] + m[2][2]
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        q = [0.25 * s, (m[2][1] - m[1][2]) / s, (m[0][2] - m[2][0]) / s, (m[1][0] - m[0][1]) / s]
    elif m[0][0] > m[1][1] and m[0][0] > m[2][2]:
        s = math.sqrt(1.0 + m[0][0] - m[1][1] - m[2][2]) * 2
        q = [(m[2][1] - m[1][2]) / s, 0.25 * s, (m[0][1] + m[1][0]) / s, (m[0][2] + m[2][0]) / s]
    elif m[1][1] > m[2][2]:
        s = math.sqrt(1.0 + m[1][1] - m[0][0] - m[2][2]) * 2
        q = [(m[0][2] - m[2][0]) / s, (m[0][1] + m[1][0]) / s, 0.25 * s, (m[1][2] + m[2][1]) / s]
    else:
        s = math.sqrt(1.0 + m[2][2] - m[0][0] - m[1][1]) * 2
        q = [(m[1][0] - m[0][1]) / s, (m[0][2] + m[2][0]) / s, (m[1][2] + m[2][1]) / s, 0.25 * s]
    n = math.sqrt(sum(c * c for c in q))
    return [c / n for c in q]


def axis_angle_to_matrix(aa):
    angle, x, y, z = aa
    n = math.sqrt(x * x + y * y + z * z)
    if n == 0:
        return [row[:] for row in IDENTITY]
    h = angle / 2
    s = math.sin(h) / n
    return quat_to_matrix([math.cos(h), x * s, y * s, z * s])


def orthonormalize(m):
    """The rotation nearest to an almost-rotation (Gram–Schmidt on the columns; for matrices whose
    columns were normalized by the caller after removing scale)."""
    c0 = [m[0][0], m[1][0], m[2][0]]
    c1 = [m[0][1], m[1][1], m[2][1]]
    n0 = math.sqrt(sum(v * v for v in c0))
    c0 = [v / n0 for v in c0]
    d = sum(a * b for a, b in zip(c0, c1))
    c1 = [b - d * a for a, b in zip(c0, c1)]
    n1 = math.sqrt(sum(v * v for v in c1))
    c1 = [v / n1 for v in c1]
    c2 = [c0[1] * c1[2] - c0[2] * c1[1], c0[2] * c1[0] - c0[0] * c1[2], c0[0] * c1[1] - c0[1] * c1[0]]
    return [[c0[i], c1[i], c2[i]] for i in range(3)]


def angle_between(a, b):
    """Angle (radians) of the rotation a⁻¹ b."""
    r = mul(transpose(a), b)
    c = max(-1.0, min(1.0, (r[0][0] + r[1][1] + r[2][2] - 1) / 2))
    return math.acos(c)
