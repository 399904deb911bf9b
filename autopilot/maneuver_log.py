"""A maneuver log (time, heading, rudder, optional yaw rate) checked on construction, its CSV form, and the error
every identification step raises for data that cannot identify the model (:class:`IdentificationError`, carrying an
:class:`Unidentifiable` reason). The estimators are in ``autopilot.identification``.
"""

from __future__ import annotations

import csv
import enum
from dataclasses import dataclass
from pathlib import Path

import numpy as np


class Unidentifiable(enum.Enum):
    """Why a log cannot identify K and T."""

    BAD_DATA = "the log is malformed"
    TOO_SHORT = "the log is too short"
    NO_EXCITATION = "the rudder does not excite the yaw dynamics"
    NOISE_ONLY = "the heading does not follow the rudder: the model explains nothing but noise"
    ILL_CONDITIONED = "the data do not pin the parameters down"
    NOT_STEADY = "the turn never reaches a steady yaw rate"


class IdentificationError(ValueError):
    """The log cannot identify the model; ``reason`` says which check failed, the message says why."""

    def __init__(self, reason: Unidentifiable, detail: str) -> None:
        super().__init__(f"{reason.value}: {detail}")
        self.reason = reason
        self.detail = detail

@dataclass(frozen=True, eq=False)
class ManeuverLog:
    """A maneuver record: sample times (s, strictly increasing), heading (rad, wrapped or not), rudder (rad) and
    optionally the measured yaw rate (rad/s). Validated on construction (IdentificationError, BAD_DATA)."""

    time_s: np.ndarray
    heading_rad: np.ndarray
    rudder_rad: np.ndarray
    yaw_rate_rad_s: np.ndarray | None = None

    def __post_init__(self) -> None:
        columns = {"time_s": self.time_s, "heading_rad": self.heading_rad, "rudder_rad": self.rudder_rad}
        if self.yaw_rate_rad_s is not None:
            columns["yaw_rate_rad_s"] = self.yaw_rate_rad_s
        n = None
        for name, values in columns.items():
            arr = np.array(values, dtype=float)  # a private, read-only copy: the log cannot change under a fit
            if arr.ndim != 1:
                raise IdentificationError(Unidentifiable.BAD_DATA, f"{name} must be 1-D, got shape {arr.shape}")
            if n is not None and arr.size != n:
                raise IdentificationError(
                    Unidentifiable.BAD_DATA, f"{name} has {arr.size} samples but time_s has {n}: lengths differ"
                )
            n = arr.size
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                raise IdentificationError(
                    Unidentifiable.BAD_DATA, f"{name} is not finite at sample {bad[0]} ({float(arr[bad[0]])!r})"
                )
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        steps = np.diff(self.time_s)
        back = np.flatnonzero(steps <= 0.0)
        if back.size:
            k = int(back[0])
            raise IdentificationError(
                Unidentifiable.BAD_DATA,
                f"time_s must increase strictly: sample {k + 1} ({float(self.time_s[k + 1])!r} s) does not come "
                f"after sample {k} ({float(self.time_s[k])!r} s)",
            )

    def __len__(self) -> int:
        return int(self.time_s.size)

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1] - self.time_s[0]) if len(self) else 0.0

    def slice(self, start: int, stop: int) -> ManeuverLog:
        rate = None if self.yaw_rate_rad_s is None else self.yaw_rate_rad_s[start:stop]
        return ManeuverLog(self.time_s[start:stop], self.heading_rad[start:stop], self.rudder_rad[start:stop], rate)


CSV_COLUMNS = ("time_s", "heading_deg", "rudder_deg", "yaw_rate_deg_s")


def load_csv(path: str | Path) -> ManeuverLog:
    """Read a log with a header row naming ``time_s, heading_deg, rudder_deg`` and optionally ``yaw_rate_deg_s``.

    Errors name the file, line and column (IdentificationError, BAD_DATA).
    """
    path = Path(path)
    try:
        return _read_csv(path)
    except UnicodeDecodeError as exc:
        raise IdentificationError(
            Unidentifiable.BAD_DATA, f"{path}: not a text CSV file (byte {exc.start} is not UTF-8)"
        ) from None


def _read_csv(path: Path) -> ManeuverLog:
    with path.open(newline="") as handle:
        reader = csv.DictReader(handle)
        header = [h.strip() for h in (reader.fieldnames or [])]
        missing = [c for c in CSV_COLUMNS[:3] if c not in header]
        if missing:
            raise IdentificationError(Unidentifiable.BAD_DATA, f"{path}:1: missing column(s) {', '.join(missing)}")
        wanted = [c for c in CSV_COLUMNS if c in header]
        data: dict[str, list[float]] = {c: [] for c in wanted}
        for row in reader:
            row = {(k or "").strip(): v for k, v in row.items()}
            for c in wanted:
                text = row.get(c)
                if text is None:  # a row with fewer fields than the header
                    raise IdentificationError(
                        Unidentifiable.BAD_DATA, f"{path}:{reader.line_num}: {c}: missing (the row is short)"
                    )
                try:
                    data[c].append(float(text))
                except (TypeError, ValueError):
                    raise IdentificationError(
                        Unidentifiable.BAD_DATA, f"{path}:{reader.line_num}: {c}: {text!r} is not a number"
                    ) from None
    rate = np.radians(data["yaw_rate_deg_s"]) if "yaw_rate_deg_s" in data else None
    return ManeuverLog(np.asarray(data["time_s"]), np.radians(data["heading_deg"]), np.radians(data["rudder_deg"]),
                       rate)  # fmt: skip


def save_csv(log: ManeuverLog, path: str | Path) -> None:
    """Write ``log`` in the format :func:`load_csv` reads (degrees at the edge)."""
    columns = [log.time_s, np.degrees(log.heading_rad), np.degrees(log.rudder_rad)]
    names = list(CSV_COLUMNS[:3])
    if log.yaw_rate_rad_s is not None:
        columns.append(np.degrees(log.yaw_rate_rad_s))
        names.append(CSV_COLUMNS[3])
    with Path(path).open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(names)
        writer.writerows(zip(*(c.tolist() for c in columns), strict=True))


__all__ = ["CSV_COLUMNS", "IdentificationError", "ManeuverLog", "Unidentifiable", "load_csv", "save_csv"]
