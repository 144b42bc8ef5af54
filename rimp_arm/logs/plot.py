"""A summary figure per run (PNG, matplotlib): per joint, the error at the sampling instants
in encoder LSBs against the +-1 LSB band, the controller's state (gains), the chamber
pressures; events marked on every axis.

Keeps one value per sampling instant (and each interval's pressure min/mean/max), not the
1 kHz rows: a 10-minute run at 50 ms is 12 000 values per series.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from rimp_arm.logs.blocks import Arm, check_sim_index, describe_event

EVENT_COLORS = {"payload_drop": "tab:red", "payload_pickup": "tab:purple"}


class PlotSink:
    """Writes `path` (.png) when the run ends (also after an interrupt: what ran so far)."""

    def __init__(self, path: str | Path, *, sim: int = 0, dpi: int = 110) -> None:
        self.path = Path(path)
        self.sim = int(sim)
        self.dpi = int(dpi)
        self._started = False
        self.written: Path | None = None

    def start(self, run: Any) -> None:
        check_sim_index(self.sim, run.sim.nsim)
        self.run = run
        self.arm = Arm(run.model, run.sim)
        self.lsb = float(run.lsb)
        self._nominal_supply = np.asarray(run.sim.nominal_supply)
        self._t: list[float] = []
        self._err: list[np.ndarray] = []
        self._internals: dict[str, list[np.ndarray]] = {}
        self._p_t: list[float] = []
        self._p: list[np.ndarray] = []  # (6, 3): min/mean/max of p_A then p_B, per joint
        self._events: list[tuple[float, str, str]] = []
        self._started = True

    def physics(self, step0: int, records: Mapping[str, np.ndarray], control: np.ndarray) -> None:
        act = records["act"][self.sim]
        pa, pb = act[:, self.arm.pa_adr], act[:, self.arm.pb_adr]
        self._p.append(
            np.stack([pa.min(0), pa.mean(0), pa.max(0), pb.min(0), pb.mean(0), pb.max(0)])
        )
        self._p_t.append((step0 + act.shape[0]) * self.arm.timestep)

    def sample(self, k, t, ref, psi, internals, profile) -> None:
        i = self.sim
        self._t.append(float(t))
        self._err.append((np.asarray(ref[i]) - np.asarray(psi[i])) / self.lsb)
        for name, v in internals.items():
            self._internals.setdefault(name, []).append(np.array(v[i], dtype=float))

    def event(self, step: int, event: Mapping[str, Any]) -> None:
        t = step * self.arm.timestep
        self._events.append((t, event["type"], describe_event(event, t, self._nominal_supply)))

    def close(self) -> None:
        if not self._started:
            return
        self._started = False
        self.written = self._render()

    def _render(self) -> Path:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        joints = self.arm.joints
        t = np.asarray(self._t)
        err = np.asarray(self._err).reshape(-1, len(joints))
        internals = {k: np.asarray(v).reshape(-1, len(joints)) for k, v in self._internals.items()}
        pt = np.asarray(self._p_t)
        p = np.asarray(self._p).reshape(-1, 6, len(joints)) / 1e6  # MPa
        t_end = max([*t, *pt, 0.0]) or 1.0

        fig = Figure(figsize=(15, 9), dpi=self.dpi, layout="constrained")
        FigureCanvasAgg(fig)
        axes = fig.subplots(3, len(joints), sharex=True, squeeze=False)
        scn = self.run.scenario
        fig.suptitle(
            f"{scn.name}: {scn['controller']['name']}, dt = "
            f"{scn['controller']['period'] * 1e3:g} ms, 1 LSB = {self.lsb * 1e3:.3f} mrad"
        )
        for j, name in enumerate(joints):
            ax = axes[0, j]
            ax.axhspan(-1.0, 1.0, color="tab:green", alpha=0.15, lw=0, label="+-1 LSB")
            if len(t):
                style = ".-" if len(t) <= 1500 else "-"  # markers only while they stay apart
                ax.plot(t, err[:, j], style, ms=2, lw=0.8, color="tab:blue", label="error")
                within = np.mean(np.abs(err[:, j]) <= 1.0) * 100
                ax.set_title(f"{name}: error at the samples ({within:.0f}% within 1 LSB)")
                lim = max(3.0, float(np.nanpercentile(np.abs(err[:, j]), 99.5)) * 1.2)
                ax.set_ylim(-lim, lim)
            else:
                ax.set_title(f"{name}: error at the samples")
            ax.set_ylabel("r - psi (LSB)")

            ax = axes[1, j]
            if internals:
                for key, v in internals.items():
                    ax.plot(t[: len(v)], v[:, j], lw=1.0, label=key)
                ax.set_ylabel("controller state")
                ax.legend(loc="best", fontsize=8)
            else:
                ax.text(0.5, 0.5, "no controller state", ha="center", transform=ax.transAxes)
            ax.set_title(f"{name}: " + (", ".join(internals) or "controller state"))

            ax = axes[2, j]
            if len(pt):
                for off, label, color in ((0, "p_A", "tab:orange"), (3, "p_B", "tab:purple")):
                    ax.fill_between(
                        pt, p[:, off, j], p[:, off + 2, j], color=color, alpha=0.25, lw=0
                    )
                    ax.plot(pt, p[:, off + 1, j], lw=1.0, color=color, label=label)
                ax.legend(loc="best", fontsize=8)
            ax.set_title(f"{name}: chamber pressures (interval min/mean/max)")
            ax.set_ylabel("MPa")
            ax.set_xlabel("t (s)")
            ax.set_xlim(0.0, t_end)

        for ev_t, kind, text in self._events:
            color = EVENT_COLORS.get(kind, "tab:gray")
            for ax in axes.ravel():
                ax.axvline(ev_t, color=color, ls="--", lw=1.0)
            axes[0, 0].annotate(
                text.split(": ", 1)[-1],
                xy=(ev_t, 1.0),
                xycoords=("data", "axes fraction"),
                xytext=(3, -12),
                textcoords="offset points",
                fontsize=8,
                color=color,
            )
        axes[0, -1].legend(loc="upper right", fontsize=8)

        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(
            dir=self.path.parent, prefix=f".{self.path.name}.", suffix=".png"
        )
        os.close(fd)
        try:
            fig.savefig(tmp, format="png")
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes it private; a figure is not
            os.replace(tmp, self.path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return self.path
