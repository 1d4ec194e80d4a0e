"""Drawing of a tether episode (``render_mode`` "rgb_array" or "human")."""

import numpy as np

__all__ = ["TetherRenderer"]


class TetherRenderer:
    """Matplotlib drawing of a tether episode: shape in the orbital frame and histories.

    ``"rgb_array"`` renders off-screen (Agg canvas, no display needed); ``"human"`` shows a
    pyplot window when the backend is interactive and otherwise only draws.
    """

    def __init__(self, render_mode: str, fps: float):
        self.render_mode = render_mode
        self.fps = fps
        self.figure = None
        self.clear()

    def clear(self) -> None:
        self.history: list[tuple[float, float, float, float]] = []

    def record(self, t: float, lam: float, theta: float, u: float) -> None:
        self.history.append((t, lam, theta, u))

    def _setup(self):
        if self.render_mode == "human":
            import matplotlib.pyplot as plt

            plt.ion()
            self.figure = plt.figure(figsize=(8, 4))
        else:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            self.figure = Figure(figsize=(8, 4), dpi=80)
            FigureCanvasAgg(self.figure)
        grid = self.figure.add_gridspec(3, 2, width_ratios=(1, 1.4))
        self.ax_shape = self.figure.add_subplot(grid[:, 0])
        self.ax_hist = [self.figure.add_subplot(grid[i, 1]) for i in range(3)]

    def draw(self, points: np.ndarray, t_end: float, u_max: float):
        if self.figure is None:
            self._setup()
        hist = np.array(self.history, dtype=float).reshape(-1, 4)
        ax = self.ax_shape
        ax.clear()
        # along-track to the right, radial up, as seen looking along the orbit normal
        ax.plot(points[:, 1], points[:, 0], "-o", ms=2, color="tab:blue")
        ax.plot(points[-1, 1], points[-1, 0], "s", color="tab:red")
        ax.plot(0.0, 0.0, "k^")
        ax.set_xlim(-0.8, 0.8)
        ax.set_ylim(-0.1, 1.1)
        ax.set_aspect("equal")
        ax.set_xlabel("along track y / L")
        ax.set_ylabel("radial x / L")
        labels = ("Lambda", "theta [deg]", "u")
        columns = (hist[:, 1], np.degrees(hist[:, 2]), hist[:, 3])
        limits = ((0.0, 1.1), (-90.0, 90.0), (0.0, u_max))
        for axis, label, column, lim in zip(self.ax_hist, labels, columns, limits, strict=True):
            axis.clear()
            axis.plot(hist[:, 0], column, color="tab:blue")
            axis.set_xlim(0.0, t_end)
            axis.set_ylim(*lim)
            axis.set_ylabel(label, fontsize=8)
            axis.tick_params(labelsize=7)
        self.ax_hist[-1].set_xlabel("tau")
        self.figure.tight_layout()
        self.figure.canvas.draw()
        if self.render_mode == "human":
            import matplotlib
            import matplotlib.pyplot as plt

            if matplotlib.get_backend().lower() != "agg":
                plt.pause(1.0 / self.fps)
            return None
        return np.asarray(self.figure.canvas.buffer_rgba())[..., :3].copy()

    def close(self) -> None:
        if self.figure is not None and self.render_mode == "human":
            import matplotlib.pyplot as plt

            plt.close(self.figure)
        self.figure = None
