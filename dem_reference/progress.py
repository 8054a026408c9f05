"""Follow a growing LIGGGHTS log of decks/compress.in (or compress_periodic.in): stage, simulated
time, q/p, kinetic energy.

:class:`LogFollower` reads the new part of the log at every :meth:`update`, parses the deck's
``DEMSTAGE`` / ``DEMINSERTED`` / ``DEMRELAXED`` / ``DEMCHECK`` / ``DEMSTATUS`` lines, the thermo rows
and the ``Loop time`` lines, and
drives a tqdm bar over simulated time (the compression's end is estimated from the strain rate and
the bar total grows if it is passed). ``insertion`` holds the end of stage 1 (``step``, ``ke`` in J,
``kin`` per grain / (P d^3) from its last thermo row; ``atoms`` from ``DEMINSERTED``), ``relaxed``
the end of stage 3 (last stage-3 thermo row, or ``DEMRELAXED``).
"""
from __future__ import annotations

import math
import re
import time
from pathlib import Path

STAGES = {1: "insert", 2: "grow", 3: "relax", 4: "compress"}
#: boundary -> the bar's name of the deck's servo pressure ``pw``: the walls' mean normal stress,
#: or (periodic box) the grain-grain contact pressure of the box
PRESSURE_LABELS = {"walls": "p_wall", "periodic": "p_contacts", "periodic_tilt": "p_contacts"}
_LABELS = {"qp": "q/p", "qpf": "q/p full", "kin": "KE/Pd3"}
_KV = re.compile(r"(\w+)=(\S+)")
_LOOP = re.compile(r"Loop time of (\S+) on (\d+) procs for (\d+) steps with (\d+) atoms")
#: the engine's banner: LIGGGHTS (Version ...) or LAMMPS (29 Sep 2021 - Update 2)
_VERSION = re.compile(r"^(?:LIGGGHTS \(Version ([^,)]+)|(LAMMPS) \(([^)]+)\))")


def _num(v):
    try:
        return int(v)
    except ValueError:
        try:
            return float(v)
        except ValueError:
            return v


class LogFollower:
    def __init__(self, log, params: dict, enabled="bar", every_s: float = 60.0,
                 boundary: str = "walls"):
        """``enabled``: "bar" (tqdm), "plain" (a text line every ``every_s``) or False/"none".
        ``boundary``: the run's ("walls" or "periodic"); it names the deck's servo pressure ``pw``
        on the bar (``PRESSURE_LABELS``)."""
        self.log = Path(log)
        self.labels = dict(_LABELS, pw=PRESSURE_LABELS[boundary])
        self.offset, self.rest = 0, ""
        self.dt = float(params["dt"])
        self.version = None
        self.error = None
        self.state: dict = {}
        self.last_check: dict = {}
        self.insertion: dict = {}
        self.relaxed: dict = {}
        self.stages_seen: list[int] = []
        self.thermo_cols: list[str] | None = None
        self.loop_s, self.particle_steps, self.steps = 0.0, 0, 0
        self.per_stage: dict = {}
        self.first_step = self.last_step = None
        self.bar = None
        self.plain = enabled == "plain"
        self.every_s, self.next_print = every_s, 0.0
        if enabled in (True, "bar"):
            try:
                from tqdm import tqdm
            except ImportError:  # progress is optional
                tqdm = None
            if tqdm is not None:
                self.bar = tqdm(total=round(self._expected_end(params), 3), unit="sim-s",
                                desc="LIGGGHTS", bar_format="{l_bar}{bar}| {n:.3f}/{total:.3f} "
                                "sim-s [{elapsed}<{remaining}{postfix}]")

    @staticmethod
    def _expected_end(params) -> float:
        dt = float(params["dt"])
        s3 = round(float(params["t_insert"]) / dt) + round(float(params["t_grow"]) / dt) \
            + round(float(params["t_relax"]) / dt)
        cs = int(params.get("compress_start", -1))
        start = s3 * dt if cs < 0 else cs * dt
        r, rho, P, I = (float(params[k]) for k in ("r", "rho", "P", "I"))
        epsdot = I / (2 * r * math.sqrt(rho / P))
        # phi 0.3 -> ~0.6 is a linear strain of 1 - 0.5**(1/3) per wall pair: 0.21/epsdot
        return start + min(float(params["t_max"]), 1.5 * 0.206 / epsdot)

    def update(self) -> None:
        try:
            with open(self.log, "r", errors="replace") as fh:
                fh.seek(self.offset)
                chunk = fh.read()
                self.offset = fh.tell()
        except FileNotFoundError:
            return
        text = self.rest + chunk
        lines = text.split("\n")
        self.rest = lines.pop()
        for line in lines:
            self._line(line)
        self._refresh()

    def _line(self, line: str) -> None:
        s = line.strip()
        if not s:
            return
        if self.version is None and (m := _VERSION.match(s)):
            self.version = (m.group(1) or f"LAMMPS {m.group(3)}").strip()
        elif s.startswith("DEMSTAGE"):
            k = int(s.split()[1])
            self.stages_seen.append(k)
            self.state["stage"] = k
        elif s.startswith("DEMINSERTED") or s.startswith("DEMRELAXED"):
            vals = {k: _num(v) for k, v in _KV.findall(s)}
            (self.insertion if s.startswith("DEMINSERTED") else self.relaxed).update(vals)
        elif s.startswith("DEMCHECK") or s.startswith("DEMFINAL"):
            vals = {k: _num(v) for k, v in _KV.findall(s)}
            if s.startswith("DEMCHECK"):
                self.last_check = vals
            self._set_step(vals.get("step"))
            self.state.update({k: vals[k] for k in ("qp", "qpf", "kin", "pw", "tc") if k in vals})
        elif s.startswith("DEMSTATUS"):
            self.state["status"] = s.split()[1]
        elif s.startswith("ERROR"):
            self.error = self.error or s
        elif m := _LOOP.match(s):
            secs, steps = float(m.group(1)), int(m.group(3))
            self.loop_s += secs
            self.steps += steps
            self.particle_steps += steps * int(m.group(4))
            st = self.per_stage.setdefault(STAGES.get(self.state.get("stage"), "output"),
                                           {"loop_s": 0.0, "steps": 0, "ranks": int(m.group(2))})
            st["loop_s"] += secs
            st["steps"] += steps
            st["particle_steps_per_s"] = st["steps"] * int(m.group(4)) / max(st["loop_s"], 1e-9)
        elif s.startswith("Step "):
            self.thermo_cols = s.split()
        elif self.thermo_cols and s[0].isdigit():
            vals = s.split()
            if len(vals) == len(self.thermo_cols):
                row = dict(zip(self.thermo_cols, vals))
                try:
                    self._set_step(int(row["Step"]))
                    for key in ("qp", "qpf", "kin", "pw"):
                        if key in row and self.state.get("stage") == 4:
                            self.state[key] = float(row[key])
                    stage = self.state.get("stage")
                    if stage in (1, 3) and "ke" in row and "kin" in row:
                        keep = {"step": int(row["Step"]), "ke": float(row["ke"]),
                                "kin": float(row["kin"])}
                        if "kinrot" in row:
                            keep["kinrot"] = float(row["kinrot"])
                        (self.insertion if stage == 1 else self.relaxed).update(keep)
                except ValueError:
                    pass
            else:
                self.thermo_cols = None

    def _set_step(self, step) -> None:
        if isinstance(step, int):
            if self.first_step is None:
                self.first_step = step
            self.last_step = step

    def _refresh(self) -> None:
        if self.last_step is None:
            return
        if self.plain and time.time() >= self.next_print:
            self.next_print = time.time() + self.every_s
            vals = " ".join(f"{self.labels[k] if k == 'pw' else k}={self.state[k]:.4g}"
                            for k in ("qp", "qpf", "kin", "pw") if k in self.state)
            print(f"[{time.strftime('%H:%M:%S')}] {self.log.parent.parent.name} stage="
                  f"{STAGES.get(self.state.get('stage'), '?')} step={self.last_step} "
                  f"t={self.last_step * self.dt:.4f} s {vals}", flush=True)
        if self.bar is None:
            return
        t = self.last_step * self.dt
        if t > self.bar.total:
            self.bar.total = round(t * 1.1, 3)
        self.bar.n = round(t, 3)
        post = {"stage": STAGES.get(self.state.get("stage"), "?")}
        for key, fmt in (("qp", "{:.2e}"), ("qpf", "{:.2e}"), ("kin", "{:.1e}"), ("pw", "{:.4g}")):
            if key in self.state:
                post[self.labels[key]] = fmt.format(self.state[key])
        self.bar.set_postfix(post, refresh=False)
        self.bar.refresh()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None

    def summary(self) -> dict:
        return {"first_step": self.first_step, "end_step": self.last_step,
                "stages": sorted(set(self.stages_seen)), "loop_s": self.loop_s,
                "steps": self.steps, "particle_steps": self.particle_steps,
                "particle_steps_per_s": self.particle_steps / self.loop_s if self.loop_s else None,
                "per_stage": self.per_stage, "last_check": self.last_check,
                "insertion": self.insertion or None, "relaxed": self.relaxed or None,
                "liggghts_version": self.version}
