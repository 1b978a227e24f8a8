"""Plots of a trace: tool position, ADC code and contact force against time.

matplotlib draws to a file with the non-interactive Agg backend (no screen
needed). Panels appear for what the trace holds: the tool's position along
each axis from `sample` events, the ADC codes from `adc` (or `bits` reads),
contact forces from `contact`, and operator actions as vertical marks.
"""

from __future__ import annotations

from typing import IO

from valemu.errors import ConfigError

from .writer import read_trace


def plot_events(events: list[dict], output: str, title: str = "") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    samples = [e for e in events if e["ev"] == "sample"]
    adc = [e for e in events if e["ev"] == "adc"]
    reads = [e for e in events if e["ev"] == "bits"]
    contact = [e for e in events if e["ev"] == "contact"]
    ops = [e for e in events if e["ev"] == "operator"]
    panels = [p for p in ("pose", "adc", "force") if {"pose": samples, "adc": adc or reads, "force": contact}[p]]
    if not panels:
        panels = ["pose"]
    fig, axes = plt.subplots(len(panels), 1, figsize=(10, 2.8 * len(panels)), sharex=True, squeeze=False)
    axes = [a[0] for a in axes]
    for ax, panel in zip(axes, panels):
        if panel == "pose":
            # samples come only while the arm moves: hold each until the next, up to the end
            t_end = events[-1]["t"]
            t = [e["t"] for e in samples] + [t_end]
            for i, name in enumerate("xyz"):
                vals = [e["tool"]["xyz_mm"][i] for e in samples]
                if vals and max(vals) - min(vals) > 1e-3:
                    ax.plot(t, vals + vals[-1:], drawstyle="steps-post", label=f"tool {name}")
            ax.set_ylabel("tool position (mm)")
        elif panel == "adc":
            if adc:
                for c in range(len(adc[0]["codes"])):
                    ax.plot([e["t"] for e in adc], [e["codes"][c] for e in adc], lw=0.8, label=f"ADC ch {c}")
            else:
                ax.plot([e["t"] for e in reads], [e["value"] for e in reads], ".", ms=2, label="BITS read")
            ax.set_ylabel("code")
        else:
            t = [e["t"] for e in contact]
            n = len(contact[0].get("force_n", [])) if contact else 0
            for i in range(n):
                label = f"force {'xyz'[i]}" if n > 1 else "force on the constraint"
                ax.plot(t, [e["force_n"][i] for e in contact], drawstyle="steps-post", label=label)
            ax.set_ylabel("contact force (N)")
        for e in ops:
            ax.axvline(e["t"], color="grey", lw=0.5, ls=":")
        if ax.lines:
            ax.legend(loc="upper right", fontsize="small")
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("controller time (s)")
    if title:
        axes[0].set_title(title)
    fig.tight_layout()
    fig.savefig(output, dpi=100)
    plt.close(fig)


def cmd_plot(args, out: IO[str], err: IO[str]) -> int:
    try:
        events = read_trace(args.trace)
    except FileNotFoundError:
        raise ConfigError(args.trace, "", "no such file") from None
    except (OSError, ValueError, UnicodeDecodeError) as e:
        raise ConfigError(args.trace, "", str(e)) from None
    if not events:
        raise ConfigError(args.trace, "", "no events: an empty trace has nothing to plot")
    start = next((e for e in events if e.get("ev") == "start"), {})
    title = f"{start.get('program', '')} on {start.get('bench', '')}".strip()
    try:
        plot_events(events, args.output, title)
    except OSError as e:
        raise ConfigError(args.output, "--output", e.strerror or str(e)) from None
    except (KeyError, TypeError, IndexError) as e:
        raise ConfigError(args.trace, "", f"not a valemu trace ({type(e).__name__}: {e})") from None
    err.write(f"valemu plot: wrote {args.output}\n")
    return 0
