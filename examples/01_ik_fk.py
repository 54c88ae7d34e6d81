"""Example 1: inverse and forward kinematics of the coursework robot.

Solves the IK of one pose (both solutions of every leg), picks a working mode, and runs the
FK of its joint angles: the pose comes back among the assembly modes.

Run: ``python examples/01_ik_fk.py``
"""

from __future__ import annotations

import math

import needleplan as npl


def main() -> None:
    robot = npl.Robot.default()
    pose = npl.Pose.from_deg(60.0, 60.0, 30.0)          # x mm, y mm, phi deg
    print(f"pose: x = {pose.x_mm:.2f} mm, y = {pose.y_mm:.2f} mm, phi = {pose.phi_deg:.2f} deg")

    sol = npl.ik(robot, pose)                           # library units: mm and radians
    print(f"reachable: {bool(sol.all_reachable)}")
    for leg in range(3):
        print(f"leg {leg + 1}: reach margin {sol.margin_mm[leg]:7.2f} mm")
        for j, branch in enumerate("+-"):
            theta = math.degrees(sol.theta_rad[leg, j])
            psi = math.degrees(sol.psi_rad[leg, j])
            print(f"  branch {branch}: theta = {theta:8.2f} deg, psi = {psi:8.2f} deg")

    mode = "+++"
    theta_rad = npl.joint_angles(robot, pose, mode)
    index = float(npl.type2_index(robot, pose, mode))
    t = ", ".join(f"{math.degrees(v):.2f}" for v in theta_rad)
    print(f"\nworking mode {mode}: theta = ({t}) deg, type-2 index {index:.4f}")

    assemblies = npl.fk(robot, theta_rad)
    print(f"forward kinematics of these joints: {len(assemblies)} assembly modes")
    for a in assemblies:
        mark = "  <- the pose above" if a.mode == mode and abs(a.pose.x_mm - pose.x_mm) < 1e-6 \
            and abs(a.pose.y_mm - pose.y_mm) < 1e-6 else ""
        print(f"  mode {a.mode}: x = {a.pose.x_mm:8.2f} mm, y = {a.pose.y_mm:8.2f} mm, "
              f"phi = {a.pose.phi_deg:7.2f} deg, type-2 index {a.type2_index:7.4f}{mark}")


if __name__ == "__main__":
    main()
