"""Drawing of an F-15 episode (``render_mode`` "rgb_array" or "human")."""

import numpy as np

from tether_env.physics.f15 import euler_from_quaternion

__all__ = ["F15Renderer"]

_DEG = np.pi / 180.0


class F15Renderer:
    """Matplotlib attitude indicator and altitude / attitude history."""

    def __init__(self, mode):
        import matplotlib

        self.mode = mode
        if mode == "human" and matplotlib.get_backend().lower() != "agg":
            import matplotlib.pyplot as plt

            self.figure = plt.figure(figsize=(8, 4), dpi=80)
            self._plt = plt
        else:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            self.figure = Figure(figsize=(8, 4), dpi=80)
            FigureCanvasAgg(self.figure)
            self._plt = None
        self.horizon = self.figure.add_subplot(1, 2, 1)
        self.trace = self.figure.add_subplot(1, 2, 2)

    def draw(self, history, command):
        times = np.array([t for t, _ in history])
        states = np.array([x for _, x in history])
        roll, pitch, _ = euler_from_quaternion(states[:, 6:10])
        ax = self.horizon
        ax.clear()
        ax.set_xlim(-1, 1)
        ax.set_ylim(-1, 1)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        offset = -pitch[-1] / (30 * _DEG)
        c, s = np.cos(-roll[-1]), np.sin(-roll[-1])
        xs = np.array([-3.0, 3.0, 3.0, -3.0])
        ys = np.array([0.0, 0.0, -3.0, -3.0]) + offset
        ax.set_facecolor("#6fa8dc")
        ax.fill(c * xs - s * ys, s * xs + c * ys, color="#8b5a2b")
        ax.plot([-0.4, -0.1, 0, 0.1, 0.4], [0, 0, -0.08, 0, 0], color="yellow", lw=3)
        ax.set_title(
            f"t = {times[-1]:.2f} s  roll {np.degrees(roll[-1]):+.1f}°  "
            f"pitch {np.degrees(pitch[-1]):+.1f}°",
            fontsize=8,
        )
        tr = self.trace
        tr.clear()
        tr.plot(times, states[:, 2] - command[2], label="altitude error (ft)")
        tr.plot(times, np.degrees(roll) * 10, label="roll x10 (deg)")
        tr.plot(times, np.degrees(pitch - command[1]) * 10, label="pitch error x10 (deg)")
        tr.set_xlabel("time (s)")
        tr.legend(fontsize=7, loc="upper left")
        self.figure.canvas.draw()
        if self.mode == "rgb_array":
            return np.asarray(self.figure.canvas.buffer_rgba())[..., :3].copy()
        if self._plt is not None:
            self._plt.pause(0.001)
        return None

    def close(self):
        if self._plt is not None:
            self._plt.close(self.figure)
