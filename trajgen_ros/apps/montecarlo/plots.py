"""
PNG figures of a campaign's envelopes: mean and mean +- sigma of each error component over time,
with the predicted sigma (dashed) and mean (dotted) of :mod:`.theory` where there is one.
"""

import numpy as np

from .runs import COMPONENTS

FIGURES = ("attitude", "velocity", "position")


def plot_envelopes(out_dir, t, count, mean, std, prediction, title):
    """
    ``envelope_attitude.png``, ``envelope_velocity.png``, ``envelope_position.png`` in ``out_dir``.

    Parameters
    ----------
    t : (G,) [s]; count : (G,) runs; mean, std : (G, C) over the runs, columns of
        :data:`~.runs.COMPONENTS`; prediction : ``theory.Prediction`` or None; title : str.

    Returns
    -------
    list of Path
    """
    from trajgen_ros.apps.paper.report import pyplot

    plt = pyplot()
    paths = []
    n_runs = int(np.max(count)) if len(count) else 0
    for fig_name in FIGURES:
        cols = [(c, name, unit) for c, (name, unit, f) in enumerate(COMPONENTS) if f == fig_name]
        nrow = (len(cols) + 1) // 2
        fig, axes = plt.subplots(nrow, 2, figsize=(11, 2.6 * nrow + 0.8), sharex=True,
                                 squeeze=False)
        for ax, (c, name, unit) in zip(axes.ravel(), cols):
            m, s = mean[:, c], std[:, c]
            ax.fill_between(t, m - s, m + s, color="C0", alpha=0.25, lw=0,
                            label="measured mean +- sigma")
            ax.plot(t, m, color="C0", lw=1.0, label="measured mean")
            if prediction is not None and name in prediction.std:
                pm, ps = prediction.mean[name], prediction.std[name]
                ax.plot(t, pm + ps, "--", color="C3", lw=1.2, label="predicted mean +- sigma")
                ax.plot(t, pm - ps, "--", color="C3", lw=1.2)
                if np.any(pm):
                    ax.plot(t, pm, ":", color="C3", lw=1.2, label="predicted mean")
            ax.set_title(name.rsplit("_", 1)[0].replace("_", " "), fontsize=10)
            ax.set_ylabel(unit)
            ax.grid(True, alpha=0.4)
        for ax in axes.ravel()[len(cols):]:
            ax.set_visible(False)
        for ax in axes[-1]:
            ax.set_xlabel("time [s]")
        axes[0, 0].legend(fontsize=8, loc="upper left")
        fig.suptitle(f"{title}: {fig_name} error envelopes over {n_runs} runs")
        fig.tight_layout()
        path = out_dir / f"envelope_{fig_name}.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        paths.append(path)
    return paths
