"""The quadrotor's airframe from the platform config: rotor, gripper and leg positions, mass and inertia.

    from dronevla_cli.airframe import DroneGeometry
    g = DroneGeometry.from_config(platform.vehicle, platform.gripper, platform.camera)
    g.inertia        # kg m^2 about the centre of mass (the body origin), body FLU

Pure numbers (no MuJoCo): the sim's scene (sim/mjcf.py), its controller and the config's feasibility
checks all read the same airframe.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dronevla_cli.config import CameraConfig, GripperConfig, VehicleConfig

# Inertia of a 250-mm class quadrotor of 1 kg (kg m^2), about its centre of mass; scaled with mass.
REFERENCE_INERTIA = (0.008, 0.008, 0.014)
FINGER_MASS_KG = 0.015
PALM_MASS_KG = 0.04
FINGER_THICKNESS_M = 0.005  # half thickness
FINGER_HALF_HEIGHT_M = 0.02
FINGER_CLOSED_GAP_M = 0.004  # half the gap left between closed, empty fingers


@dataclass(frozen=True)
class DroneGeometry:
    """Where the quadrotor's parts are, in body FLU metres; derived from the platform config."""

    rotor_xy: tuple[tuple[float, float], ...]  # in ROTORS order
    rotor_yaw_sign: tuple[float, ...]  # +1: a CW prop, whose drag turns the body CCW (+z)
    rotor_z: float
    frame_half_x: float  # the frame box stops short of the camera
    rotor_radius: float
    leg_bottom_z: float  # the body origin is this far above the floor when landed (negative)
    palm_pos: tuple[float, float, float]
    palm_face_x: float  # forward face of the palm, in the palm frame
    finger_travel: float  # slide of each finger from open to closed-on-nothing
    finger_open_y: float  # inner face of an open finger, |y| in the palm frame
    grasp_pos: tuple[float, float, float]  # the capture-zone centre (GripperConfig.offset_m)
    body_mass: float  # everything but palm and fingers
    body_com: tuple[float, float, float]
    body_inertia: tuple[float, float, float]
    inertia: tuple[float, float, float]  # of the whole vehicle about its centre of mass (the body origin)

    @staticmethod
    def from_config(vehicle: VehicleConfig, gripper: GripperConfig, camera: CameraConfig) -> DroneGeometry:
        d = vehicle.arm_length_m / math.sqrt(2.0)
        rotor_xy = ((d, d), (d, -d), (-d, d), (-d, -d))
        # Quad X (PX4 numbering): front-right and rear-left spin CCW, front-left and rear-right CW.
        yaw_sign = (1.0, -1.0, -1.0, 1.0)
        rotor_radius = max(vehicle.body_radius_m - vehicle.arm_length_m, 0.03)
        gx, gy, gz = gripper.offset_m
        palm_face = gx - 0.5 * gripper.finger_length_m - 0.004
        palm_pos = (palm_face - 0.008, gy, gz)
        finger_open_y = 0.5 * gripper.max_opening_m
        travel = finger_open_y - FINGER_CLOSED_GAP_M
        # The legs reach just below the fingers: low enough to land on, high enough to pass over the table
        # top while the fingers are at an object's centre.
        leg_bottom = min(gz - FINGER_HALF_HEIGHT_M, -0.03) - 0.01

        # The battery sits where it balances the gripper, so the vehicle's centre of mass is the body origin.
        finger_y = finger_open_y + FINGER_THICKNESS_M
        parts = [
            (PALM_MASS_KG, np.array(palm_pos)),
            (FINGER_MASS_KG, np.array([gx - 0.004, gy + finger_y, gz])),
            (FINGER_MASS_KG, np.array([gx - 0.004, gy - finger_y, gz])),
        ]
        body_mass = vehicle.mass_kg - sum(m for m, _ in parts)
        if body_mass <= 0.2 * vehicle.mass_kg:
            raise ValueError(f"vehicle.mass_kg {vehicle.mass_kg} kg is too small for the gripper")
        body_com = np.asarray(-sum(m * p for m, p in parts) / body_mass)
        target = np.array(REFERENCE_INERTIA) * vehicle.mass_kg
        # Parallel-axis terms of the point masses (and of the body's own offset), about the origin.
        extra = np.zeros(3)
        for m, p in [*parts, (body_mass, body_com)]:
            extra += m * np.array([p[1] ** 2 + p[2] ** 2, p[0] ** 2 + p[2] ** 2, p[0] ** 2 + p[1] ** 2])
        body_inertia = np.maximum(target - extra, 0.25 * target)
        return DroneGeometry(
            rotor_xy=rotor_xy,
            rotor_yaw_sign=yaw_sign,
            # Props above the camera, so they stay out of its view.
            rotor_z=max(0.03, camera.mount.offset_m[2] + 0.03),
            frame_half_x=min(max(camera.mount.offset_m[0] - 0.006, 0.03), 0.07),
            rotor_radius=rotor_radius,
            leg_bottom_z=leg_bottom,
            palm_pos=palm_pos,
            palm_face_x=palm_face - palm_pos[0],
            finger_travel=travel,
            finger_open_y=finger_open_y,
            grasp_pos=(gx, gy, gz),
            body_mass=float(body_mass),
            body_com=_vec3(body_com),
            body_inertia=_vec3(body_inertia),
            inertia=_vec3(body_inertia + extra),
        )


def _vec3(v: np.ndarray) -> tuple[float, float, float]:
    return float(v[0]), float(v[1]), float(v[2])
