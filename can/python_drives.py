#!/usr/bin/env python3
"""The four drives of the Hydraulic Shoulder as python-canopen LocalNodes,
around a shoulder model of their own, for `host run` to bring up and run.

    python3 can/python_drives.py IFACE [--eds can/shoulder-drive.eds]
        [--params FILE] [--time-scale S] [--step H] [--duration S]
        [--rt-priority N] [--trace FILE]
    python3 can/python_drives.py --self-test

Nothing here comes from the project's Rust code: the protocol side is
python-canopen (PyPI `canopen` 2.4.1 on `python-can` 4.6.1) with the drives'
EDS, the behaviour of the drive is the one docs/can.md describes, and the
mechanics are derived from docs/design.md (geometry §1.4, parameters §1.5
and §2.2), not ported.

Protocol (one python-canopen Network, one socket, four LocalNodes 1..4, each
with the object dictionary imported from the EDS with its node id):

- NMT slave: boot-up, Pre-operational, Operational, Stopped; reset node
  restores every object, reset communication those of 0x1000..0x1FFF, then
  boot-up and Pre-operational by itself (CiA 301 §7.3.2; python-canopen's
  NmtSlave stops in Initialising). Stopped: nothing but the heartbeat and
  NMT (the SDO requests are not answered, no PDO, no EMCY).
- Heartbeat producer: python-canopen's, at the period of 0x1017 as the
  master writes it (divided by the time scale: the period is simulated
  time).
- SDO server: python-canopen's, over the EDS's objects; this script adds
  the EDS's value ranges (abort 0x06090030), CiA 301's PDO re-mapping rules
  (0x06010000 while the PDO is valid or the count is not 0), 0x1003:00 and
  0x1019's rules, and the process values 0x2003..0x2006 and 0x6041 as read
  callbacks.
- TPDO: on every n-th SYNC (n = 0x1800:02), through the mapping the
  LocalNode holds in 0x1800/0x1A00 as python-canopen's PdoMap.read() parses
  it (read again after any write to them, so a re-mapping by the master
  takes effect at the next SYNC), sampled at the SYNC, packed here from the
  parsed fields (bit offset, length; CiA 301 §7.5.2.38), sent on the
  SocketCAN socket. The SYNC with and without counter (echo 0).
- RPDO: through 0x1400/0x1600 as PdoMap.read() parses them, unpacked here
  (sign-extended for a signed type; power-on mapping: this node's field of
  the broadcast 0x200, the others dummies, as the EDS's [Comments] say);
  type 0xFE/0xFF acts at once, 0..240 at the next SYNC; a frame shorter
  than the mapping, or a force beyond +-2000 N, is ignored with EMCY 0x8210.
  (python-canopen's own PdoVariable encoding and PdoMap.on_message cost
  milliseconds per frame under the VM's emulation.)
- Supervision (docs/can.md, "Timeouts", "Hold"): a drive holds when not
  Operational, after 3 SYNCs without a setpoint, after max(4 x 0x1006,
  10 ms) without a SYNC, and when the master's heartbeat (0x1016:01) is
  lost (EMCY 0x8130, the reaction of 0x1029:01; error reset when it is back).
- CiA 408-style device state (docs/can.md, "Device profile"): control word
  0x6040 -> status word 0x6041 (INIT, DISABLED, HOLD, ACTIVE and the fault
  states, transitions TR2-TR7, TR10, TR11, TR14); the bus set-point acts in
  ACTIVE, the hold set-point 0x6394:01 in HOLD; power-on control word 0x0007.

Model (class Shoulder): the platform a rigid body turning about the centre
C of the spherical joint, its mass at C1 = R (0, 0, lp), its principal
inertia about C1 (platform axes) moved to C by the parallel-axis theorem;
a payload ([payload]: mass, centre of mass from C1, principal inertia) the
same way, fixed to the platform; gravity along -z0; leg i pushes along its unit vector s_i from a_i to P_i,
torque P_i x (F_i s_i) about C; Euler's equations in the platform frame,
orientation as a unit quaternion. Each drive's force follows its command
with the first-order lag force_lag (exact over a step, command held), and
is clamped at the force limit 0x2000. The legs are the point masses of
docs/design.md §2.3: their weight exact at every step, their inertia about
C computed at the home pose and kept (a model error against the
controller's pose-dependent model, which it must reject). Hold
law (a drive's local position loop, this script's choice): F = F0 -
K (l - l0) - D l_dot from the length l0 and force F0 at the start of the
hold. Sensors: lengths and forces with Gaussian noise (the parameter
file's [sensors]), quantised to 1 um and 0.1 N as the TPDO carries them.
Integration: semi-implicit Euler at --step (default 1 ms simulated),
up to the clock whenever a frame arrives and every --tick wall seconds.
`--self-test` checks the model against truth it does not compute itself
(tests/tests/python_drives.rs).

Prints "ready" when the four nodes have booted, then, on SIGTERM / SIGINT
or after --duration, one JSON object (frames, TPDOs, SYNC-to-TPDO latency,
states, device states, remaps seen, slips, the model's final pose).
"""

import argparse
import json
import gc
import math
import os
import random
import signal
import struct
import sys
import threading
import time

# --- parameters (docs/design.md §1.5, §2.2; the parameter file's keys) ---

DEFAULTS = {
    "geometry": {"lb": 0.2, "lp": 0.25, "ld": 0.05, "lk": 0.01, "alpha": math.pi / 6},
    "dynamics": {"platform_mass": 1.0, "platform_inertia": [1.0e-3, 1.0e-3, 1.5e-3], "gravity": 9.81,
                 "cylinder_mass": 0.3, "cylinder_com": 0.06, "rod_mass": 0.1, "rod_com": 0.05},
    "plant": {"force_lag": 0.003, "force_limit": 1200.0},
    # [payload]: a rigid body fixed to the platform (an arm), centre of mass
    # from C1 in the platform frame, principal inertia about it along the
    # platform axes (docs/control.md, "Payload"). Default: the light arm of
    # docs/design.md §2.2 (Winter's tables), as PayloadParams::light_arm();
    # a file's [payload] with mass = 0: none.
    "payload": {"mass": 3.5, "com": [0.0, 0.0, 0.31], "inertia": [0.160, 0.160, 0.0044]},
    "sensors": {"length_noise": 1e-6, "force_noise": 0.2, "seed": 1},
}

# Hold law gains (this script's choice, see the module text): stiffness
# per leg and damping. About theta_x at home the legs give K sum(dl/dtheta)^2
# = 1670 N m/rad and D sum(dl/dtheta)^2 = 14.2 N m s/rad (this model's
# Jacobian, by differences). Bare platform (inertia 0.085 kg m^2, gravity's
# negative stiffness m g lp = 2.45 N m/rad): 140 rad/s, damping ratio 0.6.
# With the default light arm (1.34 kg m^2; gravity 2.45 + 3.5 g 0.56 =
# 21.7 N m/rad): 35 rad/s, damping ratio 0.15, decaying in ~0.2 s; the
# self-test's push checks it holds.
HOLD_K = 2.0e4  # N/m
HOLD_D = 170.0  # N s/m


def load_params(path):
    p = {k: dict(v) for k, v in DEFAULTS.items()}
    if path:
        import tomllib

        with open(path, "rb") as f:
            doc = tomllib.load(f)
        # A [payload] section describes the whole body: a key it leaves
        # out is zero (mass = 0: none), as in the Rust parameter file.
        if "payload" in doc:
            p["payload"] = {"mass": 0.0, "com": [0.0, 0.0, 0.0], "inertia": [0.0, 0.0, 0.0]}
        for section, values in p.items():
            for key in values:
                if key in doc.get(section, {}):
                    values[key] = doc[section][key]
    return p


# --- the mechanics ---


def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def inverse3(m):
    """The inverse of a 3x3 matrix (cofactors)."""
    (a, b, c), (d, e, f), (g, h, i) = m
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    return [[(e * i - f * h) / det, (c * h - b * i) / det, (b * f - c * e) / det],
            [(f * g - d * i) / det, (a * i - c * g) / det, (c * d - a * f) / det],
            [(d * h - e * g) / det, (b * g - a * h) / det, (a * e - b * d) / det]]


def rot_from_quat(q):
    w, x, y, z = q
    return (
        (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )


def quat_mul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def quat_from_angles(tx, ty, tz):
    """R = Rz(tz) Ry(ty) Rx(tx) (docs/design.md §1.3) as a quaternion."""

    def axis(k, t):
        q = [math.cos(t / 2), 0.0, 0.0, 0.0]
        q[1 + k] = math.sin(t / 2)
        return tuple(q)

    return quat_mul(quat_mul(axis(2, tz), axis(1, ty)), axis(0, tx))


def angles_from_rot(r):
    """docs/design.md §1.3: theta_y = asin(-R31), theta_x = atan2(R32, R33),
    theta_z = atan2(R21, R11)."""
    return (
        math.atan2(r[2][1], r[2][2]),
        math.asin(max(-1.0, min(1.0, -r[2][0]))),
        math.atan2(r[1][0], r[0][0]),
    )


class Shoulder:
    """The platform about C, four lagged leg forces; state q, w (platform
    frame angular velocity), forces F."""

    def __init__(self, params, step):
        g = params["geometry"]
        d = params["dynamics"]
        pl = params["plant"]
        s, c = g["lb"] * math.sin(g["alpha"]), g["lb"] * math.cos(g["alpha"])
        # docs/design.md §1.4: a1..a4, legs 1, 2 to P1 and 3, 4 to P2.
        self.base = ((s, -c, 0.0), (-s, -c, 0.0), (-s, c, 0.0), (s, c, 0.0))
        h = g["lp"] - g["lk"]
        self.p_local = ((0.0, -g["ld"], h), (0.0, g["ld"], h))
        self.lp = g["lp"]
        m = d["platform_mass"]
        ix, iy, iz = d["platform_inertia"]
        self.g = d["gravity"]
        self.mg = m * self.g
        # The legs: point masses, the cylinder at a_i + ec s_i, the rod at
        # P_i - er s_i (docs/design.md §2.2, §2.3).
        self.mc, self.ec = d["cylinder_mass"], d["cylinder_com"]
        self.mr, self.er = d["rod_mass"], d["rod_com"]
        # Parallel axes from C1 = (0, 0, lp) to C: + m lp^2 about x1, y1;
        # plus the legs' inertia at home (below), in the platform frame.
        inertia = [[ix + m * self.lp ** 2, 0.0, 0.0], [0.0, iy + m * self.lp ** 2, 0.0],
                   [0.0, 0.0, iz]]
        # The payload: its centre of mass c = (0, 0, lp) + com from C, its
        # inertia about C by the parallel-axis theorem, I_l + m (|c|^2 1 - c c^T),
        # constant in the platform frame; its weight at R c.
        pay = params.get("payload", DEFAULTS["payload"])
        self.pm = pay["mass"]
        com = pay["com"]
        self.pc = (com[0], com[1], self.lp + com[2])
        c2 = sum(x * x for x in self.pc)
        self.payload_inertia = [[(pay["inertia"][a] if a == b else 0.0)
                                 + self.pm * ((c2 if a == b else 0.0) - self.pc[a] * self.pc[b])
                                 for b in range(3)] for a in range(3)]
        inertia = [[inertia[a][b] + self.payload_inertia[a][b] for b in range(3)] for a in range(3)]
        self.q, self.w = (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        self._kinematics()
        legs = self.legs_inertia()
        self.inertia = [[inertia[a][b] + legs[a][b] for b in range(3)] for a in range(3)]
        self.inertia_inv = inverse3(self.inertia)
        self.lag = pl["force_lag"]
        self.h = step
        self.decay = math.exp(-step / self.lag)
        self.forces = [0.0, 0.0, 0.0, 0.0]
        self.t = 0.0
        self.steps = 0
        self._kinematics()

    def legs_inertia(self):
        """The legs' share of the inertia about C for the current pose.

        A point mass whose position p depends on P alone moves with
        p_dot = A P_dot, P_dot = w x P: the cylinder's A = (ec/l) Pi, the
        rod's A = I - (er/l) Pi, Pi = I - s s^T (p = a + ec s, p = P - er s,
        s = (P - a)/l, ds/dP = Pi/l). Its kinetic energy is 1/2 m |A P_dot|^2
        and A is symmetric with Pi^2 = Pi, so the leg adds [P]x^T K [P]x
        with K = mr s s^T + (mc (ec/l)^2 + mr (1 - er/l)^2) Pi.
        """
        out = [[0.0] * 3 for _ in range(3)]
        for i in range(4):
            p, u, l = self.points[i], self.units[i], self.lengths[i]
            kp = self.mc * (self.ec / l) ** 2 + self.mr * (1 - self.er / l) ** 2
            K = [[(self.mr - kp) * u[a] * u[b] + (kp if a == b else 0.0) for b in range(3)]
                 for a in range(3)]
            # [P]x, the matrix of P x (.)
            X = [[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]]
            for a in range(3):
                for b in range(3):
                    out[a][b] += sum(X[k][a] * K[k][j] * X[j][b] for k in range(3) for j in range(3))
        return out

    def set_pose(self, angles):
        self.q = quat_from_angles(*angles)
        self._kinematics()

    def _kinematics(self):
        """Leg lengths, unit vectors, rates of the current state."""
        r = rot_from_quat(self.q)
        self.r = r
        wx, wy, wz = self.w
        # Angular velocity in the base frame, and the columns y1, z1 of R.
        ox = r[0][0] * wx + r[0][1] * wy + r[0][2] * wz
        oy = r[1][0] * wx + r[1][1] * wy + r[1][2] * wz
        oz = r[2][0] * wx + r[2][1] * wy + r[2][2] * wz
        ld, hh = self.p_local[1][1], self.p_local[1][2]
        yx, yy, yz = r[0][1] * ld, r[1][1] * ld, r[2][1] * ld
        zx, zy, zz = r[0][2] * hh, r[1][2] * hh, r[2][2] * hh
        # P1 = R (0, -ld, h), P2 = R (0, ld, h); their velocities w x P.
        p1 = (zx - yx, zy - yy, zz - yz)
        p2 = (zx + yx, zy + yy, zz + yz)
        v1 = (oy * p1[2] - oz * p1[1], oz * p1[0] - ox * p1[2], ox * p1[1] - oy * p1[0])
        v2 = (oy * p2[2] - oz * p2[1], oz * p2[0] - ox * p2[2], ox * p2[1] - oy * p2[0])
        self.points = (p1, p1, p2, p2)
        vel = (v1, v1, v2, v2)
        lengths, units, rates = [0.0] * 4, [None] * 4, [0.0] * 4
        base = self.base
        for i in range(4):
            p, a, v = self.points[i], base[i], vel[i]
            dx, dy, dz = p[0] - a[0], p[1] - a[1], p[2] - a[2]
            l = math.sqrt(dx * dx + dy * dy + dz * dz)
            ux, uy, uz = dx / l, dy / l, dz / l
            lengths[i] = l
            units[i] = (ux, uy, uz)
            rates[i] = ux * v[0] + uy * v[1] + uz * v[2]
        self.lengths, self.units, self.rates = lengths, units, rates

    def torque(self, F):
        """The torque about C (base frame) of leg forces F, gravity on the
        platform and the legs' weight."""
        tx = ty = tz = 0.0
        for i in range(4):
            p, u, f = self.points[i], self.units[i], F[i]
            fx, fy, fz = f * u[0], f * u[1], f * u[2]
            tx += p[1] * fz - p[2] * fy
            ty += p[2] * fx - p[0] * fz
            tz += p[0] * fy - p[1] * fx
        # The legs' weight, as the force it puts on P_i (virtual work:
        # f = -g sum m A^T e_z): cylinder (ec/l) Pi e_z, rod e_z - (er/l) Pi e_z.
        g, mc, ec, mr, er = self.g, self.mc, self.ec, self.mr, self.er
        for i in range(4):
            p, u, l = self.points[i], self.units[i], self.lengths[i]
            uz = u[2]
            # Pi e_z = e_z - uz u
            pzx, pzy, pzz = -uz * u[0], -uz * u[1], 1.0 - uz * uz
            a = (mc * ec - mr * er) / l
            fx = -g * a * pzx
            fy = -g * a * pzy
            fz = -g * (a * pzz + mr)
            tx += p[1] * fz - p[2] * fy
            ty += p[2] * fx - p[0] * fz
            tz += p[0] * fy - p[1] * fx
        r = self.r
        # Gravity at C1 = R (0, 0, lp): (R13, R23, R33) lp x (0, 0, -m g).
        tx += -self.mg * r[1][2] * self.lp
        ty += self.mg * r[0][2] * self.lp
        # The payload's weight at R c: (R c) x (0, 0, -m g).
        if self.pm:
            rc = self.payload_com()
            tx += -self.pm * self.g * rc[1]
            ty += self.pm * self.g * rc[0]
        return tx, ty, tz

    def payload_com(self):
        """The payload's centre of mass from C in the base frame, R c."""
        r, c = self.r, self.pc
        return tuple(r[a][0] * c[0] + r[a][1] * c[1] + r[a][2] * c[2] for a in range(3))

    def step(self, plan):
        """One step of h. `plan[i]` is drive i's command for the step:
        `(force,)` a constant force (N, already clamped), or `(l0, f0, lim)`
        the hold law F0 - K (l - l0) - D l_dot, clamped at +-lim."""
        h = self.h
        dec = self.decay
        F = self.forces
        lengths, rates = self.lengths, self.rates
        for i in range(4):
            pl = plan[i]
            if len(pl) == 1:
                c = pl[0]
            else:
                c = pl[1] - HOLD_K * (lengths[i] - pl[0]) - HOLD_D * rates[i]
                c = -pl[2] if c < -pl[2] else (pl[2] if c > pl[2] else c)
            F[i] = c + (F[i] - c) * dec
        tx, ty, tz = self.torque(F)
        r = self.r
        # To the platform frame: R^T tau.
        bx = r[0][0] * tx + r[1][0] * ty + r[2][0] * tz
        by = r[0][1] * tx + r[1][1] * ty + r[2][1] * tz
        bz = r[0][2] * tx + r[1][2] * ty + r[2][2] * tz
        I, Ii = self.inertia, self.inertia_inv
        wx, wy, wz = self.w
        # Euler: I w_dot + w x (I w) = tau_b.
        hx = I[0][0] * wx + I[0][1] * wy + I[0][2] * wz
        hy = I[1][0] * wx + I[1][1] * wy + I[1][2] * wz
        hz = I[2][0] * wx + I[2][1] * wy + I[2][2] * wz
        ex = bx - (wy * hz - wz * hy)
        ey = by - (wz * hx - wx * hz)
        ez = bz - (wx * hy - wy * hx)
        wx += h * (Ii[0][0] * ex + Ii[0][1] * ey + Ii[0][2] * ez)
        wy += h * (Ii[1][0] * ex + Ii[1][1] * ey + Ii[1][2] * ez)
        wz += h * (Ii[2][0] * ex + Ii[2][1] * ey + Ii[2][2] * ez)
        self.w = (wx, wy, wz)
        n = math.sqrt(wx * wx + wy * wy + wz * wz)
        if n > 0.0:
            half = 0.5 * n * h
            k = math.sin(half) / n
            q = quat_mul(self.q, (math.cos(half), wx * k, wy * k, wz * k))
            qn = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
            self.q = (q[0] / qn, q[1] / qn, q[2] / qn, q[3] / qn)
        self.t += h
        self.steps += 1
        self._kinematics()

    def angles(self):
        return angles_from_rot(self.r)

    def energy(self):
        """Kinetic (with the frozen leg inertia) plus potential energy of
        the platform alone (the self-test runs it without leg masses)."""
        I = self.inertia
        w = self.w
        kin = 0.5 * sum(w[a] * I[a][b] * w[b] for a in range(3) for b in range(3))
        return kin + self.mg * self.lp * self.r[2][2] + self.pm * self.g * self.payload_com()[2]


# --- a self-test of the model against facts of docs/design.md ---


ZERO = ((0.0,), (0.0,), (0.0,), (0.0,))


def self_test():
    """Checks of the mechanics against independent truth; prints one JSON
    object, exits 1 when a check fails."""
    # The platform and the legs without a payload (whatever DEFAULTS says;
    # the payload has its own checks below).
    no_payload = {"mass": 0.0, "com": [0.0, 0.0, 0.0], "inertia": [0.0, 0.0, 0.0]}
    p = load_params(None)
    p["payload"] = dict(no_payload)
    # The platform alone (no leg masses) for the energy and statics checks.
    pp = load_params(None)
    pp["payload"] = dict(no_payload)
    pp["dynamics"]["cylinder_mass"] = pp["dynamics"]["rod_mass"] = 0.0
    out = {}
    ok = True
    m = Shoulder(p, 1e-4)
    # docs/design.md §1.7: 0.287714 m at home, all four legs.
    out["home_lengths"] = m.lengths
    ok &= all(abs(l - 0.2877143) < 1e-6 for l in m.lengths)
    # The leg rate of _kinematics against a difference of lengths along a
    # small rotation (the velocity map l_dot = s . (w x P), design.md §1.6).
    m.set_pose((0.2, -0.1, 0.3))
    m.w = (0.3, -0.5, 0.7)
    m._kinematics()
    rates = list(m.rates)
    l0 = list(m.lengths)
    dt = 1e-7
    wx, wy, wz = m.w
    n = math.sqrt(wx * wx + wy * wy + wz * wz)
    k = math.sin(0.5 * n * dt) / n
    m.q = quat_mul(m.q, (math.cos(0.5 * n * dt), wx * k, wy * k, wz * k))
    m._kinematics()
    fd = [(a - b) / dt for a, b in zip(m.lengths, l0)]
    out["rate_vs_difference"] = max(abs(a - b) for a, b in zip(rates, fd))
    ok &= out["rate_vs_difference"] < 1e-6
    # Angles round trip through the quaternion.
    back = m.angles()
    m.set_pose((0.2, -0.1, 0.3))
    out["angles_round_trip"] = max(abs(a - b) for a, b in zip(m.angles(), (0.2, -0.1, 0.3)))
    ok &= out["angles_round_trip"] < 1e-12
    del back
    # The legs' inertia against their kinetic energy by differences of the
    # point masses' positions (a + ec s, P - er s) along a small rotation.
    m = Shoulder(p, 1e-4)
    m.set_pose((0.25, -0.2, 0.15))
    d = p["dynamics"]

    def leg_points(mm):
        pts = []
        for i in range(4):
            a, u, P = mm.base[i], mm.units[i], mm.points[i]
            pts.append((d["cylinder_mass"], [a[k] + d["cylinder_com"] * u[k] for k in range(3)]))
            pts.append((d["rod_mass"], [P[k] - d["rod_com"] * u[k] for k in range(3)]))
        return pts
    worst = 0.0
    for w in ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (0.3, -0.7, 0.5)):
        M = m.legs_inertia()
        ke = 0.5 * sum(w[a] * M[a][b] * w[b] for a in range(3) for b in range(3))
        before = leg_points(m)
        q0 = m.q
        dt = 1e-7
        n = math.sqrt(sum(x * x for x in w))
        # w is in the base frame here: rotate by exp(w dt) on the left.
        k = math.sin(0.5 * n * dt) / n
        m.q = quat_mul((math.cos(0.5 * n * dt), w[0] * k, w[1] * k, w[2] * k), q0)
        m._kinematics()
        after = leg_points(m)
        ke_fd = 0.5 * sum(mass * sum(((b[k] - a[k]) / dt) ** 2 for k in range(3))
                          for (mass, a), (_, b) in zip(before, after))
        worst = max(worst, abs(ke - ke_fd) / ke_fd)
        m.q = q0
        m._kinematics()
    out["legs_inertia_vs_energy_rel"] = worst
    ok &= worst < 1e-5
    # The torque of gravity (platform and legs) against -dU/dtheta, U the
    # potential energy of every mass, by differences along rotations about
    # the base axes.

    def potential(mm):
        c1z = mm.r[2][2] * mm.lp
        return (mm.mg * c1z + mm.g * sum(mass * pt[2] for mass, pt in leg_points(mm))
                + mm.pm * mm.g * mm.payload_com()[2])

    def gravity_vs_potential(mm):
        """Worst |tau_k + dU/dphi_k| over rotations about the base axes."""
        tq = mm.torque([0.0] * 4)
        u0 = potential(mm)
        q0 = mm.q
        worst = 0.0
        for axis in range(3):
            dq = [math.cos(0.5e-7), 0.0, 0.0, 0.0]
            dq[1 + axis] = math.sin(0.5e-7)
            mm.q = quat_mul(tuple(dq), q0)
            mm._kinematics()
            worst = max(worst, abs(tq[axis] + (potential(mm) - u0) / 1e-7))
            mm.q = q0
            mm._kinematics()
        return worst
    out["gravity_torque_vs_potential_nm"] = gravity_vs_potential(m)
    ok &= out["gravity_torque_vs_potential_nm"] < 1e-6
    # A payload off the axis (a light arm, centre of mass shifted sideways):
    # its gravity torque against -dU/dtheta as above, and its inertia
    # against the kinetic energy of six points m/6 at c +- d_k e_k (d_k^2 =
    # 3 J_kk / m, J_kk = (I_ii + I_jj - I_kk) / 2: the same second moments)
    # moved along a small rotation.
    pay = load_params(None)
    pay["payload"] = {"mass": 3.5, "com": [0.02, -0.015, 0.31], "inertia": [0.15, 0.16, 0.012]}
    m = Shoulder(pay, 1e-4)
    m.set_pose((0.2, -0.25, 0.1))
    out["payload_gravity_torque_vs_potential_nm"] = gravity_vs_potential(m)
    ok &= out["payload_gravity_torque_vs_potential_nm"] < 1e-5
    pm, pc, pi = 3.5, m.pc, pay["payload"]["inertia"]
    pts = []
    for k in range(3):
        i, j = (k + 1) % 3, (k + 2) % 3
        dk = math.sqrt(3.0 * 0.5 * (pi[i] + pi[j] - pi[k]) / pm)
        for sgn in (1.0, -1.0):
            pts.append([pc[a] + (sgn * dk if a == k else 0.0) for a in range(3)])
    worst = 0.0
    for w in ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (0.3, -0.7, 0.5)):
        # w in the platform frame: each point (fixed in it) moves with w x p.
        ke_pts = 0.5 * (pm / 6.0) * sum(
            (w[1] * p[2] - w[2] * p[1]) ** 2 + (w[2] * p[0] - w[0] * p[2]) ** 2
            + (w[0] * p[1] - w[1] * p[0]) ** 2 for p in pts)
        D = m.payload_inertia
        ke = 0.5 * sum(w[a] * D[a][b] * w[b] for a in range(3) for b in range(3))
        worst = max(worst, abs(ke - ke_pts) / ke_pts)
    out["payload_inertia_vs_points_rel"] = worst
    ok &= worst < 1e-12
    # Free motion with gravity and no leg force: energy conserved (to the
    # integrator's first order at h = 1e-5 s over 0.2 s), the platform alone
    # and with the payload (no leg masses: their inertia is frozen).

    def energy_drift(params):
        mm = Shoulder(params, 1e-5)
        mm.set_pose((0.05, 0.03, 0.0))
        mm.w = (0.2, -0.1, 1.0)
        mm._kinematics()
        e0 = mm.energy()
        for _ in range(20000):
            mm.step(ZERO)
        return abs(mm.energy() - e0) / abs(e0)
    pay["dynamics"]["cylinder_mass"] = pay["dynamics"]["rod_mass"] = 0.0
    out["payload_energy_drift_rel"] = energy_drift(pay)
    out["energy_drift_rel"] = energy_drift(pp)
    ok &= out["payload_energy_drift_rel"] < 1e-3 and out["energy_drift_rel"] < 1e-3
    # Statics: gravity torque m g lp sin(theta) about x0 at theta_x = 0.3
    # (the centre of mass leans towards -y0), balanced by legs 3, 4 (P2) vs
    # 1, 2 (P1) forces from the principle of virtual work, computed here by
    # a difference of lengths: tau = sum F_i dl_i/dtheta_x.
    m = Shoulder(pp, 1e-4)
    tx = 0.3
    m.set_pose((tx, 0.0, 0.0))
    la = list(m.lengths)
    m.set_pose((tx + 1e-7, 0.0, 0.0))
    dl = [(b - a) / 1e-7 for a, b in zip(la, m.lengths)]
    m.set_pose((tx, 0.0, 0.0))
    need = p["dynamics"]["platform_mass"] * 9.81 * 0.25 * math.sin(tx)
    # Gravity's torque about x0 is +m g lp sin(theta_x) (it tips the
    # platform further); the legs must give -need: equal magnitudes, the
    # sign against each leg's dl.
    scale = need / sum(abs(x) for x in dl)
    hold = [-scale * (1 if x > 0 else -1) for x in dl]
    m.forces = list(hold)
    for _ in range(200):
        m.step([(f,) for f in hold])
    out["static_drift_rad"] = abs(m.angles()[0] - tx)
    ok &= out["static_drift_rad"] < 1e-6
    # The force lag: a step command reaches 1 - 1/e of itself in force_lag.
    m = Shoulder(p, 1e-4)
    for _ in range(30):
        m.step(((100.0,), (0.0,), (0.0,), (0.0,)))
    out["lag_at_tau"] = m.forces[0]
    ok &= abs(m.forces[0] - 100.0 * (1 - math.exp(-1))) < 1e-6
    # The hold law holds the top-heavy platform at home against a push.
    m = Shoulder(p, 1e-3)
    m.w = (0.5, -0.3, 0.8)
    m._kinematics()
    l0 = list(m.lengths)
    peak = 0.0
    for _ in range(1000):
        m.step([(x, 0.0, 1e9) for x in l0])
        peak = max(peak, max(abs(a) for a in m.angles()))
    out["hold_peak_rad"] = peak
    ok &= 1e-4 < peak < 0.02
    out["hold_after_push_rad"] = max(abs(a) for a in m.angles())
    out["hold_rate_after_1s"] = max(abs(x) for x in m.w)
    ok &= out["hold_after_push_rad"] < 0.02 and out["hold_rate_after_1s"] < 1e-3
    # The device state machine against docs/can.md ("Device profile"):
    # 0111 from INIT goes to ACTIVE, 0000 from ACTIVE to INIT, M = 0 from
    # ACTIVE to HOLD, H = M = 0 from HOLD to DISABLED; a fault state is left
    # only by R's rising edge with the state's own bits.
    dt_cases = [
        (INIT, 0b0111, False, ACTIVE), (ACTIVE, 0b0000, False, INIT), (ACTIVE, 0b0011, False, HOLD),
        (HOLD, 0b0001, False, DISABLED), (INIT, 0b0001, False, DISABLED), (DISABLED, 0b0000, False, INIT),
        (FAULT_DISABLED, 0b1001, True, DISABLED), (FAULT_DISABLED, 0b1001, False, FAULT_DISABLED),
        (FAULT_HOLD, 0b1011, True, HOLD), (FAULT_HOLD, 0b1001, True, FAULT_HOLD),
        (FAULT_INIT, 0b1000, True, INIT),
    ]
    bad = [c for c in dt_cases if device_transition(c[0], c[1], c[2]) != c[3]]
    out["device_state_cases_failed"] = len(bad)
    ok &= not bad
    # Speed of one step (for the time budget in the VM).
    t0 = time.process_time()
    for _ in range(2000):
        m.step(ZERO)
    out["step_us"] = (time.process_time() - t0) / 2000 * 1e6
    out["ok"] = bool(ok)
    print(json.dumps(out))
    return 0 if ok else 1


# --- the drives ---

ABORT_RANGE = 0x06090030  # value range of parameter exceeded (CiA 301 table 22)
ABORT_MAPPING = 0x06010000  # unsupported access to an object
ABORT_STATE = 0x08000022  # data cannot be stored: present device state
NOT_VALID = 1 << 31
NOISE_MASK = 4095
# CiA 301 signed integer data types (INTEGER8/16/32/24/40/48/56/64).
SIGNED = {0x02, 0x03, 0x04, 0x10, 0x12, 0x13, 0x14, 0x15}

# Status nibble of 0x2005 (docs/can.md, "Signals"): 1 enabled, 2 hold, 4
# limited, 8 fault.
ENABLED, HOLD_FLAG, LIMITED, FAULT_FLAG = 1, 2, 4, 8

# Device states as their status word bits R M H D (docs/can.md, "Device
# profile (CiA 408-style)", after the Moog ACV manual §5.2.3).
INIT, DISABLED, HOLD, ACTIVE = 0b1000, 0b1001, 0b1011, 0b1111
FAULT_INIT, FAULT_DISABLED, FAULT_HOLD = 0b0000, 0b0001, 0b0011
STATE_NAMES = {INIT: "INIT", DISABLED: "DISABLED", HOLD: "HOLD", ACTIVE: "ACTIVE",
               FAULT_INIT: "FAULT_INIT", FAULT_DISABLED: "FAULT_DISABLED", FAULT_HOLD: "FAULT_HOLD"}


def device_transition(state, cw, r_edge):
    """The device state after control word `cw` (bits D H M R = 0..3),
    applying every transition whose condition holds, in turn."""
    d, hb, m = cw & 1, (cw >> 1) & 1, (cw >> 2) & 1
    for _ in range(8):
        new = state
        if state == INIT and d:
            new = DISABLED  # TR2
        elif state == DISABLED and d and hb:
            new = HOLD  # TR3
        elif state == HOLD and d and hb and m:
            new = ACTIVE  # TR4
        elif state == ACTIVE and not m:
            new = HOLD  # TR5
        elif state == HOLD and not hb and not m:
            new = DISABLED  # TR6
        elif state == DISABLED and not d and not hb and not m:
            new = INIT  # TR7
        elif r_edge and state in (FAULT_DISABLED, FAULT_HOLD, FAULT_INIT) and (cw & 0b0111) == (state & 0b0111):
            new = state | 0b1000  # TR10, TR11, TR14
            r_edge = False
        if new == state:
            return state
        state = new
    return state


class SimClock:
    """Simulated time = scale x wall time since the start (as `host run
    --time-scale`)."""

    def __init__(self, scale):
        self.scale = scale
        self.t0 = time.monotonic()
        self.epoch0 = time.time()

    def now(self):
        return self.scale * (time.monotonic() - self.t0)

    def at(self, epoch):
        """Simulated time of a wall-clock stamp (a frame's kernel time)."""
        return self.scale * (epoch - self.epoch0)


class Drive:
    """One LocalNode and its drive behaviour."""

    def __init__(self, app, node_id, eds):
        import canopen

        self.app = app
        self.id = node_id
        self.leg = node_id - 1
        self.od = canopen.import_od(eds, node_id)
        self.node = canopen.LocalNode(node_id, self.od)
        rng = random.Random(1000 * app.params["sensors"]["seed"] + node_id)
        # Gaussian sensor noise ([sensors]), drawn once: a table read in turn
        # (random.gauss per sample costs too much under emulation).
        sl, sf = app.params["sensors"]["length_noise"], app.params["sensors"]["force_noise"]
        self.noise_l = [rng.gauss(0.0, sl) for _ in range(NOISE_MASK + 1)]
        self.noise_f = [rng.gauss(0.0, sf) for _ in range(NOISE_MASK + 1)]
        self.noise_at = 0
        self.tpdo_message = None
        self.rpdo_cob = None
        self.stats = {"tpdo": 0, "rpdo": 0, "rpdo_ignored": 0, "syncs": 0, "emcy": [],
                      "nmt": [], "remaps": 0, "tpdo_lengths": [], "control_words": [],
                      "device_states": [], "sync_losses": 0, "master_lost": 0,
                      "sdo_refused": [], "limited": 0}
        self.power_on()

    # -- object dictionary --

    def power_on(self):
        """Power-on values (also reset node): the EDS defaults, plus this
        node's field of the broadcast setpoint RPDO (EDS [Comments])."""
        self.node.data_store.clear()
        self.cache = {}
        self.set_raw(0x1600, self.id, 0x20020010)
        self.device_state = ACTIVE
        self.control_word = 0x0007
        self.reset_communication_state()
        self.setpoint = None  # force (N) applied, or None: hold
        self.pending = None
        self.hold_ref = None  # (l0, F0) of the current hold
        self.limited = False
        self.error_register = 0
        self.history = []

    def reset_communication_state(self):
        for index in list(self.node.data_store):
            if 0x1000 <= index <= 0x1FFF:
                del self.node.data_store[index]
        self.cache = {}
        self.app.subscriptions_dirty = True
        if self.id and 0x1600 not in self.node.data_store:
            self.set_raw(0x1600, self.id, 0x20020010)
        self.history = []
        self.syncs_without_setpoint = 0
        self.last_sync_t = None
        self.master_last = None
        self.master_lost = False
        self.tpdo_count = 0
        self.tpdo_dirty = True
        self.rpdo_dirty = True
        self.sync_cob = None

    def raw(self, index, sub=0):
        """An object's value as the LocalNode holds it (cached: every write
        goes through on_write or set_raw, which keep the cache)."""
        key = (index, sub)
        v = self.cache.get(key)
        if v is not None:
            return v
        obj = self.od[index]
        if not hasattr(obj, "encode_raw"):
            obj = obj[sub]
        try:
            v = obj.decode_raw(self.node.data_store[index][sub])
        except KeyError:
            v = obj.default
        self.cache[key] = v
        return v

    def set_raw(self, index, sub, value):
        obj = self.od[index]
        if not hasattr(obj, "encode_raw"):
            obj = obj[sub]
        self.node.data_store.setdefault(index, {})[sub] = obj.encode_raw(value)
        self.cache[(index, sub)] = value

    def on_read(self, index, subindex, od):
        """Process values sampled at the read."""
        if index == 0x2004:
            return self.app.position_raw(self)
        if index == 0x2006:
            return self.app.force_raw(self)
        if index == 0x2005:
            return self.status_nibble()
        if index == 0x2003:
            return self.last_counter if hasattr(self, "last_counter") else 0
        if index == 0x6041:
            return self.status_word()
        if index == 0x1001:
            return self.error_register
        if index == 0x1003:
            if subindex == 0:
                return len(self.history)
            return self.history[subindex - 1] if subindex <= len(self.history) else 0
        return None

    def on_write(self, index, subindex, od, data):
        """CiA 301 / docs/can.md rules on top of python-canopen's server;
        an exception refuses the write (python-canopen sends the abort)."""
        from canopen.sdo import SdoAbortedError

        value = od.decode_raw(data)
        if od.min is not None and isinstance(value, int) and not od.min <= value <= od.max:
            self.stats["sdo_refused"].append([index, subindex, ABORT_RANGE])
            raise SdoAbortedError(ABORT_RANGE)
        if index in (0x1600, 0x1A00):
            comm = 0x1400 if index == 0x1600 else 0x1800
            if not self.raw(comm, 1) & NOT_VALID or (subindex > 0 and self.raw(index, 0) != 0):
                self.stats["sdo_refused"].append([index, subindex, ABORT_MAPPING])
                raise SdoAbortedError(ABORT_MAPPING)
            if subindex == 0 and value > 8:
                raise SdoAbortedError(0x06040042)
        if index in (0x1400, 0x1800) and subindex == 1:
            old = self.raw(index, 1)
            if not old & NOT_VALID and not value & NOT_VALID and (value & 0x7FF) != (old & 0x7FF):
                raise SdoAbortedError(ABORT_RANGE)
        if index == 0x1019:
            if self.raw(0x1006) != 0:
                raise SdoAbortedError(ABORT_STATE)
            if value == 1:
                raise SdoAbortedError(ABORT_RANGE)
        if index == 0x1003:
            if value != 0:
                raise SdoAbortedError(ABORT_RANGE)
            self.history = []
        if index in (0x1400, 0x1600):
            self.rpdo_dirty = True
        if index in (0x1800, 0x1A00):
            self.tpdo_dirty = True
            self.stats["remaps"] += 1
        if index in (0x1005, 0x1016):
            self.sync_cob = None
            self.app.subscriptions_dirty = True
        self.cache[(index, subindex)] = value
        if index == 0x6040:
            with self.app.lock:
                self.app.advance()
                r_edge = bool(value & 8) and not self.control_word & 8
                old = self.device_state
                self.device_state = device_transition(self.device_state, value, r_edge)
                self.control_word = value
                self.stats["control_words"].append(value)
                if self.device_state != old:
                    self.stats["device_states"].append(STATE_NAMES[self.device_state])
                    self.hold_ref = None
        if index == 0x2002:
            with self.app.lock:
                self.app.advance()
                if self.node.nmt.state == "OPERATIONAL":
                    self.apply_setpoint(value)

    # -- behaviour --

    def status_word(self):
        sw = self.device_state
        if self.limited:
            sw |= 1 << 10  # limit value reached
        return sw

    def following(self):
        return self.command_kind() == "bus"

    def command_kind(self):
        """'bus', 'hold_setpoint' or 'hold' (docs/can.md, "Hold" and the
        device states)."""
        if self.node.nmt.state != "OPERATIONAL" or self.master_lost:
            return "hold"
        if self.device_state == ACTIVE and self.setpoint is not None:
            return "bus"
        if self.device_state in (HOLD, FAULT_HOLD):
            return "hold_setpoint"
        return "hold"

    def status_nibble(self):
        s = ENABLED if self.following() else HOLD_FLAG
        if self.limited:
            s |= LIMITED
        if self.error_register:
            s |= FAULT_FLAG
        return s

    def force_limit(self):
        return self.raw(0x2000) * 0.1

    def apply_setpoint(self, raw):
        f = raw * 0.1
        lim = self.force_limit()
        self.limited = abs(f) > lim
        if self.limited:
            self.stats["limited"] += 1
        self.setpoint = max(-lim, min(lim, f))
        self.syncs_without_setpoint = 0

    def plan(self):
        """This drive's command until the next frame (Shoulder.step)."""
        kind = self.command_kind()
        lim = self.force_limit()
        if kind == "bus":
            self.hold_ref = None
            return (self.setpoint,)
        if kind == "hold_setpoint":
            self.hold_ref = None
            return (max(-lim, min(lim, self.raw(0x6394, 1) * 0.1)),)
        if self.hold_ref is None:
            m = self.app.model
            self.hold_ref = (m.lengths[self.leg], m.forces[self.leg])
            self.app.hold_entries += 1
        return (self.hold_ref[0], self.hold_ref[1], lim)

    def emcy(self, code):
        """EMCY (not in Stopped, CiA 301) and the error history 0x1003."""
        if code:
            self.error_register |= 0x11 if code & 0xFF00 == 0x8100 else 0x01
            entry = (self.error_register << 16) | code
            self.history = ([entry] + self.history)[:8]
        else:
            self.error_register = 0
        self.stats["emcy"].append(code)
        if self.node.nmt.state != "STOPPED":
            self.node.emcy.send(code, self.error_register)

    def supervise(self, now):
        """Timeouts at simulated time `now` (s)."""
        period_us = self.raw(0x1006)
        if period_us and self.last_sync_t is not None and self.setpoint is not None:
            if now - self.last_sync_t > max(4 * period_us * 1e-6, 0.010):
                self.setpoint = None
                self.stats["sync_losses"] += 1
        consumer = self.raw(0x1016, 1)
        ms = consumer & 0xFFFF
        if ms and self.master_last is not None and not self.master_lost:
            if now - self.master_last > ms * 1e-3:
                self.master_lost = True
                self.stats["master_lost"] += 1
                self.emcy(0x8130)
                reaction = self.raw(0x1029, 1)
                if reaction == 0 and self.node.nmt.state == "OPERATIONAL":
                    self.nmt_state("PRE-OPERATIONAL")
                elif reaction == 2:
                    self.nmt_state("STOPPED")

    def nmt_state(self, name):
        self.node.nmt.state = name
        self.stats["nmt"].append(name)

    def on_master_heartbeat(self, now):
        self.master_last = now
        if self.master_lost:
            self.master_lost = False
            self.emcy(0x0000)

    @staticmethod
    def _unsubscribe(network, cob_id, callback):
        if cob_id is not None and callback in network.subscribers.get(cob_id, ()):
            network.unsubscribe(cob_id, callback)

    def reread_pdos(self, network):
        """The PDOs from the LocalNode's own 0x1400/0x1600/0x1800/0x1A00."""
        if self.rpdo_dirty:
            rmap = self.node.rpdo[1]
            self._unsubscribe(network, self.rpdo_cob, self.on_rpdo_frame)
            rmap.read()
            # python-canopen parsed 0x1400/0x1600; the frame is decoded here
            # from its fields (python-canopen's PdoMap.on_message and
            # PdoVariable decoding cost milliseconds per frame under TCG).
            self._unsubscribe(network, rmap.cob_id, rmap.on_message)
            self.rpdo_fields = [(v.index, v.offset, v.length, v.od.data_type in SIGNED)
                                for v in rmap.map]
            self.rpdo_bits = rmap.length
            self.rpdo_sync = rmap.trans_type is not None and rmap.trans_type <= 240
            self.rpdo_cob = rmap.cob_id if rmap.enabled and rmap.map else None
            if self.rpdo_cob is not None:
                network.subscribe(self.rpdo_cob, self.on_rpdo_frame)
            self.rpdo_dirty = False
        if self.tpdo_dirty:
            tmap = self.node.tpdo[1]
            tmap.read()
            self._unsubscribe(network, tmap.cob_id, tmap.on_message)  # sent, never received
            # The fields python-canopen read from 0x1A00: (index, sub, bit
            # offset, bits), laid from bit 0 little-endian (CiA 301 §7.5.2.38).
            codes = {0x2003: 0, 0x2004: 1, 0x2005: 2, 0x2006: 3, 0x6041: 4, 0x2002: 5, 0x6040: 6}
            self.tpdo_fields = [(codes.get(v.index, 7), v.offset, (1 << v.length) - 1) for v in tmap.map]
            self.tpdo_bytes = (tmap.length + 7) // 8
            self.tpdo_every = max(1, tmap.trans_type or 1)
            self.tpdo_message = True if tmap.enabled and tmap.map else None
            self.tpdo_cob = tmap.cob_id
            self.stats["tpdo_lengths"].append(tmap.length)
            self.tpdo_dirty = False

    def on_rpdo_frame(self, can_id, data, ts):
        """The RPDO through this node's mapping (0x1600): fields from bit 0,
        little-endian, a signed type sign-extended from its mapped length."""
        if self.node.nmt._state != 5:
            return
        self.stats["rpdo"] += 1
        if len(data) * 8 < self.rpdo_bits:
            self.stats["rpdo_ignored"] += 1
            self.emcy(0x8210)
            return
        word = int.from_bytes(data, "little")
        force = None
        cw = None
        for index, offset, bits, signed in self.rpdo_fields:
            v = (word >> offset) & ((1 << bits) - 1)
            if signed and v >> (bits - 1):
                v -= 1 << bits
            if index == 0x2002:
                force = v
            elif index == 0x6040:
                cw = v
        if force is not None and not -20000 <= force <= 20000:
            self.stats["rpdo_ignored"] += 1
            self.emcy(0x8210)
            return
        if cw is not None and cw != self.control_word:
            self.on_write(0x6040, 0, self.od[0x6040], self.od[0x6040].encode_raw(cw))
        if force is not None:
            self.set_raw(0x2002, 0, force)
            if self.rpdo_sync:
                self.pending = force
            else:
                self.apply_setpoint(force)

    def on_sync(self, counter, now, t_rx):
        """The SYNC: the synchronous RPDO, the setpoint timeout, the TPDO."""
        self.last_sync_t = now
        self.last_counter = counter
        if self.node.nmt.state != "OPERATIONAL":
            return
        self.stats["syncs"] += 1
        if self.pending is not None:
            self.apply_setpoint(self.pending)
            self.pending = None
        elif self.setpoint is not None:
            self.syncs_without_setpoint += 1
            if self.syncs_without_setpoint > 3:
                self.setpoint = None
        if self.tpdo_message is None:
            return
        self.tpdo_count += 1
        if self.tpdo_count < self.tpdo_every:
            return
        self.tpdo_count = 0
        app = self.app
        word = 0
        for code, offset, mask in self.tpdo_fields:
            if code == 1:
                v = app.position_raw(self)
            elif code == 3:
                v = app.force_raw(self)
            elif code == 0:
                v = counter
            elif code == 2:
                v = self.status_nibble()
            elif code == 4:
                v = self.status_word()
            elif code == 5:
                v = self.raw(0x2002)
            elif code == 6:
                v = self.control_word
            else:
                v = 0  # a dummy
            word |= (v & mask) << offset
        app.send(self.tpdo_cob, word.to_bytes(self.tpdo_bytes, "little"))
        self.stats["tpdo"] += 1
        t = time.time()
        self.app.latencies.append(t - t_rx)
        self.app.handling.append(t - self.app._seen)
        if t - t_rx > 0.04 and len(self.app.spikes) < 40:
            self.app.spikes.append([round(now, 3), self.id, round((t - t_rx) * 1e3, 1),
                                    round((self.app._seen - t_rx) * 1e3, 1)])


def stats_ms(values):
    """min / p50 / p99 / max of durations (s) in ms."""
    v = sorted(values)
    if not v:
        return {"n": 0}
    return {"n": len(v), "min": v[0] * 1e3, "p50": v[len(v) // 2] * 1e3,
            "p99": v[min(len(v) - 1, int(0.99 * len(v)))] * 1e3, "max": v[-1] * 1e3}


class App:
    """The network, the four drives and the model; one lock for all."""

    def __init__(self, args):
        import can
        import canopen

        self.args = args
        self.params = load_params(args.params)
        self.clock = SimClock(args.time_scale)
        self.model = Shoulder(self.params, args.step)
        self.lock = threading.RLock()
        self.subscriptions_dirty = True
        self.rt_pending = bool(args.rt_priority)
        self.rt_set = False
        self.latencies = []
        self.handling = []  # frame seen by this process to TPDO sent
        self.spikes = []  # [t, node, SYNC-to-TPDO ms, SYNC-to-seen ms] beyond 40 ms
        self.hold_steps = 0
        self.hold_entries = 0
        self.slipped = 0.0
        self.slips = 0
        self.max_lag = 0.0
        self.frames_in = 0
        self.malformed_sync = 0
        self.max_angle = 0.0
        self.poses = []
        self.step_cpu = 0.0
        self.network = canopen.Network()
        self.drives = [Drive(self, n, args.eds) for n in (1, 2, 3, 4)]
        for d in self.drives:
            self.network.add_node(d.node)
            d.node.add_read_callback(d.on_read)
            d.node.add_write_callback(d.on_write)
            # Our NMT handler and SDO filter replace python-canopen's
            # subscriptions (they call its NmtSlave and SdoServer).
            self.network.unsubscribe(0, d.node.nmt.on_command)
            self.network.unsubscribe(d.node.sdo.rx_cobid, d.node.sdo.on_request)
            self.network.subscribe(d.node.sdo.rx_cobid, self.sdo_filter(d))
            self._scale_heartbeat(d)
        self.network.subscribe(0, self.on_nmt)
        self.network.listeners.insert(0, _frame_hook(self))
        self.network.connect(interface=args.interface, channel=args.iface)
        self.bus = self.network.bus
        # The TPDOs go straight to python-can's SocketCAN socket as struct
        # can_frame (linux/can.h: id, dlc, 3 pad bytes, 8 data bytes):
        # python-can's send() selects and builds the frame per call, ~0.5 ms
        # under TCG. Other interfaces (tests outside the VM) use send().
        self.sock = getattr(self.bus, "socket", None) if args.interface == "socketcan" else None
        self.subscribed_syncs = set()
        self.subscribed_master = set()

    def _scale_heartbeat(self, d):
        """The heartbeat period 0x1017 is simulated time."""
        orig = d.node.nmt.start_heartbeat
        scale = self.args.time_scale

        def start(ms):
            orig(ms / scale if ms else 0)
        d.node.nmt.start_heartbeat = start

    def sdo_filter(self, d):
        def on_request(can_id, data, ts):
            # CiA 301: no SDO in Stopped (nor while initialising).
            if d.node.nmt.state in ("PRE-OPERATIONAL", "OPERATIONAL"):
                d.node.sdo.on_request(can_id, data, ts)
        return on_request

    # -- the model --

    def advance(self):
        """Integrate up to the clock (called with the lock held)."""
        now = self.clock.now()
        m = self.model
        lag = now - m.t
        self.max_lag = max(self.max_lag, lag)
        if lag > self.args.max_lag:
            drop = lag - self.args.max_lag
            self.slipped += drop
            self.slips += 1
            m.t += drop
        # Timeouts first: they decide the commands of the steps to now.
        for d in self.drives:
            d.supervise(now)
        plan = [d.plan() for d in self.drives]
        holding = sum(len(p) == 3 for p in plan)
        c0 = time.process_time()
        n0 = m.steps
        while m.t + m.h <= now:
            m.step(plan)
        self.hold_steps += holding * (m.steps - n0)
        self.step_cpu += time.process_time() - c0
        return now

    def send(self, cob_id, data):
        if self.sock is not None:
            self.sock.send(struct.pack("=IB3x8s", cob_id, len(data), data))
        else:
            import can

            self.bus.send(can.Message(arbitration_id=cob_id, data=data, is_extended_id=False))

    def position_raw(self, d):
        """The LVDT: length plus noise, in um (the TPDO's 1 um)."""
        d.noise_at = (d.noise_at + 1) & NOISE_MASK
        v = int(round((self.model.lengths[d.leg] + d.noise_l[d.noise_at]) * 1e6))
        return 0 if v < 0 else (0xFFFFF if v > 0xFFFFF else v)

    def force_raw(self, d):
        """The load cell: force plus noise, in 0.1 N."""
        v = int(round((self.model.forces[d.leg] + d.noise_f[d.noise_at]) * 10.0))
        return -20000 if v < -20000 else (20000 if v > 20000 else v)

    # -- frames --

    def on_frame(self, msg):
        """Before python-canopen's dispatch: the plant up to now, the
        subscriptions that follow the dictionary (SYNC id, master heartbeat)."""
        if self.rt_pending:
            # The receiving thread (python-can's notifier) at SCHED_FIFO.
            self.rt_pending = False
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.args.rt_priority))
                self.rt_set = True
            except OSError as e:
                print("python_drives: --rt-priority: %s" % e, file=sys.stderr)
        with self.lock:
            self.frames_in += 1
            self._seen = time.time()
            now = self.advance()
            for d in self.drives if self.subscriptions_dirty else ():
                if d.sync_cob is None:
                    d.sync_cob = d.raw(0x1005) & 0x7FF
                    if d.sync_cob not in self.subscribed_syncs:
                        self.network.subscribe(d.sync_cob, self.on_sync)
                        self.subscribed_syncs.add(d.sync_cob)
                master = (d.raw(0x1016, 1) >> 16) & 0x7F
                if master and master not in self.subscribed_master:
                    self.network.subscribe(0x700 + master, self.on_heartbeat)
                    self.subscribed_master.add(master)
            self.subscriptions_dirty = False
            for d in self.drives:
                if d.rpdo_dirty or d.tpdo_dirty:
                    d.reread_pdos(self.network)
            self._now = now
            self._rx = msg.timestamp

    def on_sync(self, can_id, data, ts):
        with self.lock:
            if len(data) > 1 or (len(data) == 1 and not 1 <= data[0] <= 240):
                self.malformed_sync += 1
                return
            counter = data[0] if data else 0
            for d in self.drives:
                if d.sync_cob == can_id:
                    d.on_sync(counter, self._now, self._rx)
            if self.drives[0].node.nmt._state == 5:
                # The pose at the SYNC (angles computed at the end).
                self.poses.append((self._rx, counter, self.model.q))

    def on_heartbeat(self, can_id, data, ts):
        with self.lock:
            for d in self.drives:
                consumer = d.raw(0x1016, 1)
                if 0x700 + ((consumer >> 16) & 0x7F) == can_id and len(data) == 1:
                    d.on_master_heartbeat(self._now)

    def on_nmt(self, can_id, data, ts):
        if len(data) != 2:
            return
        cmd, target = data[0], data[1]
        if cmd not in (0x01, 0x02, 0x80, 0x81, 0x82):
            return
        with self.lock:
            for d in self.drives:
                if target not in (0, d.id):
                    continue
                d.stats["nmt"].append(cmd)
                if cmd in (0x81, 0x82):
                    d.node.nmt.stop_heartbeat()
                    if cmd == 0x81:
                        d.power_on()
                    else:
                        d.reset_communication_state()
                    d.setpoint = None
                    d.pending = None
                    self.boot(d)
                else:
                    d.node.nmt.send_command(cmd)
                    if d.node.nmt.state != "OPERATIONAL":
                        d.setpoint = None

    def boot(self, d):
        """Boot-up message, then Pre-operational with the heartbeat."""
        d.node.nmt.send_command(0x82)  # state Initialising: sends the boot-up
        d.node.nmt.state = "PRE-OPERATIONAL"

    def trace_rows(self):
        """(t simulated, SYNC counter, theta_x, theta_y, theta_z) per SYNC."""
        rows = []
        for t_rx, counter, q in self.poses:
            a = angles_from_rot(rot_from_quat(q))
            rows.append((round(self.clock.at(t_rx), 6), counter) + tuple(round(x, 7) for x in a))
        return rows

    def report(self):
        rows = self.trace_rows()
        self.max_angle = max([self.max_angle] + [max(abs(x) for x in r[2:]) for r in rows])
        lat = sorted(self.latencies)

        def q(p):
            return lat[min(len(lat) - 1, int(p * len(lat)))] * 1e3 if lat else None
        m = self.model
        return {
            "time_scale": self.args.time_scale,
            "rt_priority": self.args.rt_priority if self.rt_set else None,
            "step_s": m.h,
            "sim_time_s": m.t,
            "plant_steps": m.steps,
            "plant_cpu_s": self.step_cpu,
            "frames_in": self.frames_in,
            "malformed_sync": self.malformed_sync,
            "sync_to_tpdo_ms": {"n": len(lat), "min": q(0.0), "p50": q(0.5), "p99": q(0.99),
                                "max": lat[-1] * 1e3 if lat else None},
            "handling_ms": stats_ms(self.handling),
            "latency_spikes": self.spikes,
            "slipped_s": self.slipped, "slips": self.slips, "max_lag_s": self.max_lag,
            "hold_steps": self.hold_steps, "hold_entries": self.hold_entries,
            "max_angle_rad": self.max_angle,
            "theta_rad": list(m.angles()),
            "lengths_m": list(m.lengths),
            "forces_n": list(m.forces),
            "drives": {str(d.id): dict(d.stats, state=d.node.nmt.state,
                                       device_state=STATE_NAMES.get(d.device_state),
                                       heartbeat_ms=d.raw(0x1017), cycle_period_us=d.raw(0x1006),
                                       consumer=d.raw(0x1016, 1), force_limit_raw=d.raw(0x2000))
                       for d in self.drives},
        }


def _frame_hook(app):
    """A python-can listener ahead of python-canopen's."""
    import can

    class FrameHook(can.Listener):
        def on_message_received(self, msg):
            if not msg.is_error_frame and not msg.is_remote_frame and not msg.is_extended_id:
                app.on_frame(msg)

        def on_error(self, exc):
            print("python_drives: listener error: %r" % (exc,), file=sys.stderr)

    return FrameHook()


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("iface")
    ap.add_argument("--interface", default="socketcan", help="python-can interface")
    ap.add_argument("--eds", default=None, help="the drives' EDS (default can/shoulder-drive.eds)")
    ap.add_argument("--params", default=None, help="parameter file (TOML), as host --params")
    ap.add_argument("--time-scale", type=float, default=1.0)
    ap.add_argument("--step", type=float, default=1e-3, help="integration step (s, simulated)")
    ap.add_argument("--max-lag", type=float, default=0.05,
                    help="the plant drops time beyond this lag behind the clock (s, simulated)")
    ap.add_argument("--tick", type=float, default=0.1,
                    help="wall seconds between integrations when no frame comes")
    ap.add_argument("--duration", type=float, default=600.0, help="wall seconds, then stop")
    ap.add_argument("--rt-priority", type=int, default=0,
                    help="SCHED_FIFO priority of the receiving thread (1-99, root)")
    ap.add_argument("--trace", default=None, help="CSV of the model's pose at every SYNC")
    args = ap.parse_args()
    if not 0 < args.time_scale <= 1 or not 0 < args.step <= 0.01:
        ap.error("--time-scale in (0, 1], --step in (0, 0.01]")
    if args.eds is None:
        import os

        args.eds = os.path.join(os.path.dirname(os.path.abspath(__file__)), "shoulder-drive.eds")
    app = App(args)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *a: stop.set())
    signal.signal(signal.SIGINT, lambda *a: stop.set())
    with app.lock:
        for d in app.drives:
            d.reread_pdos(app.network)
        # The clock starts with the nodes' boot (importing four EDS files
        # takes seconds under emulation).
        app.clock = SimClock(args.time_scale)
        app.model.t = 0.0
        for d in app.drives:
            app.boot(d)
    # No cyclic garbage collector during the run (a full collection took
    # tens of ms under TCG): what is built at start is frozen, the frames'
    # objects are freed by reference counting.
    gc.collect()
    gc.freeze()
    gc.disable()
    sys.setswitchinterval(0.001)
    print("ready", flush=True)
    end = time.monotonic() + args.duration
    while not stop.is_set() and time.monotonic() < end:
        stop.wait(args.tick)
        with app.lock:
            app.advance()
    with app.lock:
        for d in app.drives:
            d.node.nmt.stop_heartbeat()
        rep = app.report()
    app.network.disconnect()
    if args.trace:
        with open(args.trace, "w") as f:
            f.write("t,counter,theta_x,theta_y,theta_z\n")
            for row in app.trace_rows():
                f.write(",".join(str(v) for v in row) + "\n")
    print(json.dumps(rep), flush=True)
    return 0


if __name__ == "__main__":
    if "--self-test" in sys.argv:
        sys.exit(self_test())
    sys.exit(main())
