"""The page of ``maglev view`` on a viser server: the machine in 3-D with the body live
(magnified), the controls, the texts and the plots, drawn from a ``view_model.Model``; no ROS.

The solids come from ``maglev_description.scene``: the coils and sensors fixed in the base
frame, the body's parts children of one frame ``/body`` whose pose is ``scene.magnified`` of the
true pose (one transform per update), the reference's plate likewise under ``/reference``. The
coils are coloured by their delivered current (``scene.current_rgba``), a coil or sensor the
stack named failed in ``scene.FAILED_RGBA``. The controls hand ``view_model.Request`` s to
``submit`` and what they did to ``say`` (neither may block: viser runs the callbacks in its
threads); the page shows the model's replies. Lengths in m (the scene), µm and µrad (texts and
plots), currents in A.
"""

from __future__ import annotations

from typing import Callable, Dict

import numpy as np

from maglev_description import scene
from maglev_description.machine import AXIS_NAMES, COIL_NAMES, DEFAULT, Machine
from maglev_tools import view_model
from maglev_tools.view_model import Model, Request

#: The scene, the texts and the plots are refreshed at most this often [s].
SCENE_PERIOD_S, TEXT_PERIOD_S, PLOT_PERIOD_S = 0.1, 0.25, 0.5
SENSOR_FAULTS = ("stuck", "dead", "noisy", "jump")
#: The drawn body is moved when it moved by half a pixel of the default view (about 0.4 mm a
#: pixel) or turned by 2 mrad (drawn, so after the magnification) [m, rad]; a coil is
#: recoloured when a channel changed by COLOUR_STEP of 255; a series has at most PLOT_POINTS.
DRAW_TOL_M, DRAW_TOL_RAD, COLOUR_STEP, PLOT_POINTS = 0.2e-3, 2e-3, 4, 150
#: A colour per coil for the current plot (coil order).
COIL_COLOURS = ("#1f77b4", "#aec7e8", "#ff7f0e", "#ffbb78", "#2ca02c", "#98df8a", "#d62728",
                "#ff9896", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf")
TRUE_COLOUR, REFERENCE_COLOUR = "#c8961e", "#555555"
#: Layout [px]: the plots' panel (left), the controls' (right), the plots' heights.
PLOT_WIDTH_PX, CONTROL_WIDTH_PX, AXIS_PLOT_PX, CURRENT_PLOT_PX = 440, 400, 100, 150
#: uPlot's axes (x: 28 px tall; y: wide enough for "-1500", a tick label every 20 px at
#: least) and padding (top, right, bottom, left) [px].
AXES, PADDING = ({"size": 28}, {"size": 56, "space": 20}), (10, 16, 0, 0)


def rgb(rgba) -> tuple:
    """An RGBA in [0, 1] as viser's RGB integers."""
    return tuple(int(round(255 * float(c))) for c in tuple(rgba)[:3])


def _solid(server, name: str, part: scene.Part):
    """One of the scene's solids as a viser node ``name`` (its pose in the parent's frame;
    translucent if its alpha is below 1; no shadows)."""
    colour, alpha = rgb(part.rgba), part.rgba[3]
    kw = dict(wxyz=part.quaternion, position=part.position, cast_shadow=False,
              receive_shadow=False, opacity=None if alpha >= 1.0 else float(alpha))
    if part.kind == "cylinder":
        return server.scene.add_cylinder(name, radius=part.size[0] / 2, height=part.size[2],
                                         color=colour, **kw)
    return server.scene.add_box(name, color=colour, dimensions=part.size, **kw)


class Page:
    """The page on ``server`` (a ``viser.ViserServer``); ``refresh(model, now_s)`` from one
    thread draws the model's state (the scene, the texts and the plots at most every
    SCENE_PERIOD_S, TEXT_PERIOD_S and PLOT_PERIOD_S of wall time ``now_s`` [s])."""

    def __init__(self, server, submit: Callable[[Request], None], say: Callable[[str], None],
                 magnification: float = scene.MAGNIFICATION, machine: Machine = DEFAULT):
        if not (np.isfinite(magnification) and magnification > 0):
            raise ValueError(f"magnification = {magnification!r} is invalid: allowed a finite "
                             "number > 0")
        self.server, self.submit, self.say = server, submit, say
        self.factor, self.machine = magnification, machine
        self._shown: Dict[str, object] = {}  # what each handle shows now (sent on a change)
        self._next_scene = self._next_text = self._next_plot = 0.0
        self._scene()
        self._gui()

    # -- building --

    def _scene(self) -> None:
        s = self.server
        s.scene.set_up_direction("+z")
        # no image-based lighting and no shadows: a browser without a GPU renders the scene
        # in software, and the environment map's filtering stalled it for seconds
        s.scene.configure_environment_map(hdri=None)
        s.scene.configure_default_lights(enabled=True, cast_shadow=False)
        s.scene.add_light_ambient("/ambient", intensity=0.6)
        s.initial_camera.position = (0.22, -0.30, 0.10)
        s.initial_camera.look_at = (0.0, 0.0, -0.04)
        self.coils = [_solid(s, f"/coils/{i}", p) for i, p in enumerate(scene.coils(self.machine))]
        self.sensors = [_solid(s, f"/sensors/{i}", p)
                        for i, p in enumerate(scene.sensors(self.machine))]
        self.body = s.scene.add_frame("/body", show_axes=False)
        for i, p in enumerate(scene.body(self.machine)):
            _solid(s, f"/body/{i}", p)
        self.reference = s.scene.add_frame("/reference", show_axes=False, visible=False)
        plate = scene.body(self.machine, scene.BODY_RGBA["reference"])[0]
        _solid(s, "/reference/plate", plate)

    def _gui(self) -> None:
        g, limit = self.server.gui, self.machine.current_limit_a
        g.configure_theme(control_width="large", show_share_button=False)
        g.main_panel.dock_right()
        g.main_panel.set_width(CONTROL_WIDTH_PX)
        g.add_markdown(f"**motion ×{self.factor:g}** (the body's displacement and rotation "
                       f"drawn magnified) · coils: red +{limit:g} A, grey 0, blue −{limit:g} A,"
                       " magenta failed · yellow plate: the reference")
        self.stack = g.add_text("stack", "no stack", disabled=True, multiline=True)
        self.mode = g.add_text("mode", "–", disabled=True)
        self.z = g.add_text("body z", "z = –", disabled=True)
        g.add_button("levitate").on_click(
            lambda _: self._send(Request("trigger", "controller", "levitate", what="levitate")))
        g.add_button("land").on_click(
            lambda _: self._send(Request("trigger", "controller", "land", what="land")))
        with g.add_folder("set-point step"):
            self.axis = g.add_dropdown("axis", AXIS_NAMES, initial_value="x")
            self.value = g.add_text("value", "100um", hint="with a unit: m mm um nm | rad mrad "
                                    "urad deg (bare: SI)")
            g.add_button("step").on_click(lambda _: self._step())
        with g.add_folder("Hall sensor fault"):
            self.sensor = g.add_dropdown("sensor", self.machine.sensor_names)
            self.fault = g.add_dropdown("fault", SENSOR_FAULTS)
            g.add_button("inject").on_click(lambda _: self._fault(self.fault.value))
            g.add_button("clear").on_click(lambda _: self._fault("none"))
        self.reply = g.add_text("reply", "–", disabled=True)
        self.diagnostics = g.add_markdown("diagnostics: none yet")
        panel = g.add_panel()
        self.plots = {}
        with panel.add_tab("plots"):
            g.add_markdown(f"last {view_model.WINDOW_S:g} s of plant time [s]: true (gold), "
                           "reference (dashed)")
            for a in AXIS_NAMES:
                self.plots[a] = g.add_uplot(
                    (np.zeros(0),) * 3, ({"label": "t [s]"},
                                         {"label": "true", "stroke": TRUE_COLOUR, "width": 1.5},
                                         {"label": "reference", "stroke": REFERENCE_COLOUR,
                                          "dash": [4, 4]}),
                    title=f"{a} [{view_model.UNITS[a]}]", scales={"x": {"time": False}},
                    axes=AXES, padding=PADDING, legend={"show": False}, height=AXIS_PLOT_PX)
            self.plots["currents"] = g.add_uplot(
                (np.zeros(0),) * (1 + len(COIL_NAMES)),
                ({"label": "t [s]"},) + tuple({"label": n, "stroke": c, "width": 1.0}
                                              for n, c in zip(COIL_NAMES, COIL_COLOURS)),
                title="delivered coil currents [A]", scales={"x": {"time": False}},
                axes=AXES, padding=PADDING, height=CURRENT_PLOT_PX)
        panel.dock_left()
        panel.set_width(PLOT_WIDTH_PX)

    # -- controls (viser's threads) --

    def _send(self, request: Request) -> None:
        self.say(f"{request.what}: sent …")
        self.submit(request)

    def _step(self) -> None:
        try:
            request = view_model.step_request(str(self.axis.value), str(self.value.value))
        except ValueError as err:
            self.say(f"step not sent: {err}")
            return
        self._send(request)

    def _fault(self, mode: str) -> None:
        sensor = str(self.sensor.value)
        self._send(Request("set", "plant", f"fault.hall.{sensor}", mode,
                           f"fault.hall.{sensor} = {mode}"))

    # -- drawing --

    def _set(self, handle, value, attribute: str = "value") -> None:
        """Set ``handle.<attribute>`` if it changed (each set is a message to every client)."""
        key = f"{id(handle)}.{attribute}"
        if self._shown.get(key) != value:
            self._shown[key] = value
            setattr(handle, attribute, value)

    def refresh(self, model: Model, now_s: float) -> None:
        if now_s >= self._next_scene:
            self._next_scene = now_s + SCENE_PERIOD_S
            with self.server.atomic():  # the scene's changes reach the browser together
                self._draw_machine(model)
        if now_s >= self._next_text:
            self._next_text = now_s + TEXT_PERIOD_S
            self._set(self.stack, model.stack_text(now_s))
            self._set(self.mode, model.mode_text())
            self._set(self.z, model.axis_text("z"))
            if model.reply:
                self._set(self.reply, model.reply)
            self._set(self.diagnostics, model.diagnostics_text(), "content")
        if now_s >= self._next_plot:
            self._next_plot = now_s + PLOT_PERIOD_S
            self._draw_plots(model)

    def _draw_machine(self, model: Model) -> None:
        for frame, pose in ((self.body, model.pose), (self.reference, model.reference)):
            if pose is not None:
                self._place(frame, *scene.magnified(pose, self.factor))
        self._set(self.reference, model.reference is not None, "visible")
        currents = model.currents
        rgba = scene.current_rgba(np.zeros(len(self.coils)) if currents is None else currents,
                                  self.machine.current_limit_a)
        for handle, name, colour in zip(self.coils, COIL_NAMES, rgba):
            self._colour(handle, scene.FAILED_RGBA if name in model.coils_failed else colour)
        for handle, name in zip(self.sensors, self.machine.sensor_names):
            failed = name in model.sensors_failed
            self._colour(handle, scene.FAILED_RGBA if failed else scene.SENSOR_RGBA)

    def _place(self, frame, position: np.ndarray, wxyz: np.ndarray) -> None:
        """Move ``frame`` to the drawn pose if it moved by DRAW_TOL_M or turned by
        DRAW_TOL_RAD since it was last moved (each move makes the browser render frames)."""
        key = f"{id(frame)}.pose"
        last = self._shown.get(key)
        if last is not None:
            turn = 2.0 * np.arccos(min(1.0, abs(float(np.dot(last[1], wxyz)))))
            if np.linalg.norm(position - last[0]) < DRAW_TOL_M and turn < DRAW_TOL_RAD:
                return
        self._shown[key] = (position, wxyz)
        frame.position, frame.wxyz = tuple(position.tolist()), tuple(wxyz.tolist())

    def _colour(self, handle, rgba) -> None:
        """Colour ``handle`` if its colour changed by COLOUR_STEP in a channel (of 255)."""
        key, new = f"{id(handle)}.color", np.array(rgb(rgba))
        last = self._shown.get(key)
        if last is None or np.max(np.abs(new - last)) >= COLOUR_STEP:
            self._shown[key] = new
            handle.color = tuple(int(v) for v in new)

    def _draw_plots(self, model: Model) -> None:
        every = max(1, -(-len(model.plant) // PLOT_POINTS))  # at most PLOT_POINTS a series
        for a in AXIS_NAMES:
            self.plots[a].data = tuple(v[::every] for v in model.axis_series(a))
        self.plots["currents"].data = tuple(v[::every] for v in model.current_series())
