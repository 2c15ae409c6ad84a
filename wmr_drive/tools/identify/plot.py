"""One figure per wheel: the commanded steps, the measured speed and the fitted model over it.

The windows the fit used are shaded; the model is drawn only inside them (it restarts from the
measurement at each window's start). matplotlib is optional (`pip install wmr-drive[plot]`),
imported lazily on the non-interactive Agg backend (`tools.plot.pyplot`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import numpy.typing as npt

from wmr_drive.tools.identify.fit import WheelDynamicsFit
from wmr_drive.tools.plot import pyplot

__all__ = ["wheel_figure"]

Array = npt.NDArray[np.float64]


def wheel_figure(path: str | Path, wheel: str, t_s: Array, command_rad_s: Array, measured_rad_s: Array,
                 model_rad_s: Array, windows: Sequence[tuple[int, int]], fit: WheelDynamicsFit) -> Path:
    """Write the PNG of one wheel to `path` [s, rad/s]; returns the path."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(10, 4.5), layout="constrained")
    try:
        for i0, i1 in windows:
            ax.axvspan(t_s[i0], t_s[min(i1, len(t_s)) - 1], color="0.92", zorder=0)
        ax.step(t_s, command_rad_s, where="post", color="tab:gray", lw=1.0, label="commanded")
        ax.plot(t_s, measured_rad_s, color="tab:blue", lw=1.0, label="measured")
        ax.plot(t_s, model_rad_s, color="tab:red", lw=1.0, ls="--", label="model (free run)")
        ax.set_xlabel("t [s]")
        ax.set_ylabel(f"{wheel} wheel speed [rad/s]")
        ax.set_title(f"{wheel}: dead time {fit.delay_s * 1e3:.1f} ms (total {fit.total_delay_s * 1e3:.1f} ms), "
                     f"tau {fit.time_constant_s * 1e3:.1f} ms, gain {fit.gain:.3f}, "
                     f"free-run RMS {fit.fit_rms_rad_s:.3f} rad/s")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best")
        out = Path(path)
        fig.savefig(out, dpi=110)
    finally:
        plt.close(fig)
    return out
