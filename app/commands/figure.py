"""`gelloforce figure contact`: the paper's Fig. 2 (leader current in contact), from one command.

Runs the simulated contact scenario (:mod:`gelloforce.sim.contact_episode`) under ``none`` and
``fp`` and writes, into ``--out``:

- ``contact.csv``: one row per controller and loop tick, with the hand's press depth,
  the leader's goal current (in the servo's direction, given per joint as
  ``servo_sign_j<n>``) and feedback torque (in the joint's), the estimated and the simulator's true
  ``tau_ext`` on joints 2 and 4 (the shoulder and the elbow, which carry a downward push);
- ``contact.png``: leader current on joints 2 and 4 over time for both controllers, beside
  the estimated ``tau_ext`` and the ground-truth contact torque, with the contact phase
  shaded.
"""

from __future__ import annotations

import argparse
import csv
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from gelloforce.app.cli import CommandError
from gelloforce.control.feedback.gain_limits import DEFAULT_K_F
from gelloforce.learning.plot import save_figure
from gelloforce.sim.contact_episode import ContactTrace

if TYPE_CHECKING:
    from matplotlib.axes import Axes

#: Joints the figure shows (1-based, as the paper names them).
FIGURE_JOINTS = (2, 4)

FIGURE_EXAMPLE = """examples:
  gelloforce figure contact --out results/fig2
  gelloforce figure contact --k-f 0.03 --out runs/fig2_kf003
"""


def csv_columns() -> list[str]:
    columns = ["controller", "k_f", "t_s", "press_fraction"]
    for j in FIGURE_JOINTS:
        columns += [
            f"servo_sign_j{j}",
            f"leader_goal_current_j{j}_ma",
            f"tau_leader_j{j}_nm",
            f"tau_ext_j{j}_nm",
            f"tau_ext_true_j{j}_nm",
        ]
    return columns


def write_csv(traces: Sequence[ContactTrace], path: Path) -> Path:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(csv_columns())
        for trace in traces:
            for k, t in enumerate(trace.t_s):
                row: list[object] = [trace.controller, trace.k_f, f"{t:.3f}"]
                row.append(f"{trace.depth_fraction[k]:.4f}")
                for j in FIGURE_JOINTS:
                    i = j - 1
                    row += [
                        int(trace.servo_signs[i]),
                        f"{trace.leader_goal_current_ma[k, i]:.2f}",
                        f"{trace.tau_leader_nm[k, i]:.5f}",
                        f"{trace.tau_ext_nm[k, i]:.4f}",
                        f"{trace.tau_ext_true_nm[k, i]:.4f}",
                    ]
                writer.writerow(row)
    tmp.replace(path)
    return path


def plot_contact(traces: Sequence[ContactTrace], path: Path) -> Path:
    """Two rows (joints 2 and 4), two columns (leader current; tau_ext estimated/true)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(
        len(FIGURE_JOINTS), 2, figsize=(10, 5.5), dpi=110, sharex=True, squeeze=False
    )
    styles = {"none": dict(color="0.45", ls="--"), "fp": dict(color="tab:red", ls="-")}
    for row, j in enumerate(FIGURE_JOINTS):
        i = j - 1
        current_ax, torque_ax = axes[row]
        for trace in traces:
            style = styles.get(trace.controller, {})
            label = (
                trace.controller
                if trace.controller == "none"
                else f"{trace.controller} (k_f={trace.k_f:g})"
            )
            current_ax.plot(trace.t_s, trace.leader_goal_current_ma[:, i], label=label, **style)
            if trace.controller != "none":
                torque_ax.plot(
                    trace.t_s, trace.tau_ext_nm[:, i], color="tab:blue", label="tau_ext estimated"
                )
                torque_ax.plot(
                    trace.t_s,
                    trace.tau_ext_true_nm[:, i],
                    color="k",
                    lw=0.8,
                    ls=":",
                    label="contact torque (ground truth)",
                )
        for ax in (current_ax, torque_ax):
            _shade_contact(ax, traces[0])
            ax.grid(True, alpha=0.3)
            ax.axhline(0.0, color="0.7", lw=0.6)
        current_ax.set_ylabel(f"joint {j}\nleader current (mA)")
        torque_ax.set_ylabel(f"joint {j}\nfollower torque (Nm)")
    signs = ", ".join(
        f"joint {j} {'reversed' if traces[0].servo_signs[j - 1] < 0 else 'direct'}"
        for j in FIGURE_JOINTS
    )
    axes[0][0].set_title(f"Leader goal current (servo frame: {signs})", fontsize=10)
    axes[0][1].set_title("External torque at the follower", fontsize=10)
    axes[0][0].legend(loc="best", fontsize=8)
    axes[0][1].legend(loc="best", fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("time since the hand started (s)")
    fig.suptitle("Pushing the follower into a fixed block through the virtual GELLO")
    fig.tight_layout()
    return save_figure(fig, path)


def _shade_contact(ax: Axes, trace: ContactTrace) -> None:
    pressing = trace.depth_fraction > 0.0
    if pressing.any():
        t = trace.t_s[pressing]
        ax.axvspan(float(t[0]), float(t[-1]), color="tab:orange", alpha=0.08, lw=0)


def figure_contact(args: argparse.Namespace) -> int:
    from gelloforce.sim.contact_episode import run_contact_episodes

    if args.k_f <= 0:
        raise CommandError("--k-f must be > 0 (the fp run needs a feedback gain)")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    traces = run_contact_episodes(("none", "fp"), k_f=args.k_f)
    for trace in traces:
        if trace.faults:
            raise CommandError(f"the {trace.controller} run faulted: {', '.join(trace.faults)}")
    csv_path = write_csv(traces, out / "contact.csv")
    png_path = plot_contact(traces, out / "contact.png")
    for trace in traces:
        peak = {j: float(abs(trace.leader_goal_current_ma[:, j - 1]).max()) for j in FIGURE_JOINTS}
        print(
            f"{trace.controller:>4}: peak leader current "
            + ", ".join(f"joint {j} {v:.0f} mA" for j, v in peak.items())
        )
    print(f"wrote {csv_path} and {png_path}")
    return 0


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "figure",
        help="the paper's figures from the simulated rig (contact: Fig. 2)",
        epilog=FIGURE_EXAMPLE,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    which = p.add_subparsers(dest="figure", metavar="FIGURE", required=True)
    contact = which.add_parser(
        "contact", help="leader current on joints 2 and 4 while the follower is pushed into a block"
    )
    contact.add_argument("--out", default="results/fig2", help="directory for contact.csv/png")
    contact.add_argument(
        "--k-f", type=float, default=DEFAULT_K_F, help="the fp run's feedback gain"
    )
    contact.set_defaults(func=figure_contact)
