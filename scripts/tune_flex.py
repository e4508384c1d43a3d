"""Size the racket throat (stiffness, damping) and the drive gain from the MJCF inertias.

The hit axis and the throat hinge form a two-inertia system. With the rigid-body mass
matrix M = [[M_qq, M_qf], [M_fq, M_ff]] of (q, flex) at the hit pose and a throat
stiffness k, the voltage-to-angle response has

* its resonance (pole pair) at  omega_p^2 = k M_qq / det(M),
* its antiresonance (zero pair) at omega_z^2 = k / M_ff,

so k = omega_p^2 det(M) / M_qq puts the first resonance at the wanted frequency, and the
damping c = 2 zeta sqrt(k det(M) / M_qq) gives it the damping ratio zeta. The ratio of the
two frequencies depends on the inertias alone: (omega_z / omega_p)^2 = 1 - M_qf^2 / (M_qq M_ff);
with the compliance at the racket's clamp (M_qf = M_ff, the racket's inertia about the hit
axis), the antiresonance wanted needs M_ff = M_qq (1 - (f_z / f_p)^2) beyond the compliance,
which the script prints beside what the MJCF holds. The drive gain for an acceleration a at
the drive limit u_max is M_qq a / u_max (the rigid, frictionless axis: the time-optimal serve
on the identified model is longer, so the MJCF's gain is sized with ``badminton plan``,
assets/README.md step 6).

    python scripts/tune_flex.py [--resonance-hz 10] [--antiresonance-hz 9.2] [--zeta 0.04] [--accel 51.7]

prints the values to write into assets/badminton_robot.xml (racket_flex stiffness and
damping, hit_motor gear) and what the current MJCF holds.
"""

from __future__ import annotations

import argparse
import math

import mujoco
import numpy as np

from badminton_twin.twin import Twin


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--resonance-hz", type=float, default=10.0)
    ap.add_argument("--antiresonance-hz", type=float, default=9.2)
    ap.add_argument("--zeta", type=float, default=0.04)
    ap.add_argument("--accel", type=float, default=51.7, help="rad/s^2 at the drive limit")
    args = ap.parse_args()
    tw = Twin()
    m, d = tw.model, mujoco.MjData(tw.model)
    mujoco.mj_resetDataKeyframe(m, d, m.key("hit_pose").id)
    mujoco.mj_forward(m, d)
    full = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, full)
    i, j = tw.addresses.hit_qvel, tw.addresses.flex_qvel
    mass = full[np.ix_([i, j], [i, j])]
    det = float(np.linalg.det(mass))
    wp = 2 * math.pi * args.resonance_hz
    k = wp**2 * det / mass[0, 0]
    c = 2 * args.zeta * math.sqrt(k * det / mass[0, 0])
    gain = mass[0, 0] * args.accel / tw.drive_limit_v
    flex = m.joint("racket_flex")
    k_now = float(m.jnt_stiffness[flex.id])
    print(f"mass matrix (q, flex) at q = 0: {mass.tolist()}")
    print(f"wanted : stiffness {k:.3f} N m/rad, damping {c:.5f} N m s/rad, gear {gain:.2f} N m/V")
    print(
        f"in MJCF: stiffness {k_now:.3f}, damping {float(m.dof_damping[j]):.5f}, "
        f"gear {tw.torque_per_volt_nm_v:.2f}"
    )
    print(
        f"MJCF resonance {math.sqrt(k_now * mass[0, 0] / det) / 2 / math.pi:.2f} Hz, "
        f"antiresonance {math.sqrt(k_now / mass[1, 1]) / 2 / math.pi:.2f} Hz, "
        f"acceleration {tw.nominal_acceleration_rad_s2():.2f} rad/s^2"
    )
    ratio = (args.antiresonance_hz / args.resonance_hz) ** 2
    print(
        f"an antiresonance of {args.antiresonance_hz:g} Hz needs M_ff = {mass[0, 0] * (1 - ratio):.4f} kg m^2 "
        f"beyond a clamp compliance; the MJCF has {mass[1, 1]:.4f}"
    )


if __name__ == "__main__":
    main()
