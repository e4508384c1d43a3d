"""The racket-shuttle contact of a serve, read from the twin's contact log (:mod:`.serve`)."""

from __future__ import annotations

import math

import mujoco

from badminton_twin.twin.model import Twin
from badminton_twin.twin.score import ContactRecord, ServeRecording
from badminton_twin.twin.serve_timeline import GRID_TOL_S

__all__ = ["finish_contact", "watch_contact"]


def watch_contact(twin: Twin, c: ContactRecord, i: int, settle_steps: int) -> bool:
    """After physics step i: note the first racket-shuttle contact (the twin logs them at
    every contact substep, so a 1 ms contact between two samples is not missed), and the
    shuttle's flight ``settle_steps`` after it once it no longer touches. Returns whether
    to go on watching (:attr:`ContactRecord.pending`)."""
    log = twin.contacts
    first = log.first
    if first is not None and c.first_step < 0:
        c.first_step = min(i - 1, math.floor(first.time_s / twin.timestep_s + GRID_TOL_S))
        c.time_s = first.time_s
        c.point_m = first.point_m
        c.sweet_spot_m = first.sweet_spot_m
        c.racket_speed_m_s = first.racket_speed_m_s
        c.part = first.part
    if not log.touching and c.pending and i - 1 - c.first_step >= settle_steps:
        c.shuttle_velocity_m_s, c.shuttle_spin_rad_s = (
            twin.shuttle_com_velocity(),
            twin.shuttle_spin_rad_s(),
        )
    return c.pending


def finish_contact(twin: Twin, rec: ServeRecording) -> None:
    """A shuttle still touching at the end: its flight is read from the last state."""
    c = rec.contact
    if c.pending:
        mujoco.mj_forward(twin.model, twin.data)
        c.shuttle_velocity_m_s, c.shuttle_spin_rad_s = (
            twin.shuttle_com_velocity(),
            twin.shuttle_spin_rad_s(),
        )
