"""The envs' ``rgb_array`` frames: the vehicles drawn with numpy + Pillow (no figure per frame).

Every env's ``render()`` builds a :class:`Renderer` once and hands it its ``_draw(canvas)``;
``_draw`` passes plain numbers (the current state, the reference, the env's render history)
to one of the ``draw_*`` functions here. This package imports nothing from the envs.

Frames (``FRAME_SIZE`` = 640 x 400 RGB uint8): a title bar (env id, scenario, time in s),
the vehicle on the left (cart-pole side view; QTR and hover frame in a 3-D view with the
reference attitude as a dashed ghost; USV formation in the north-east plane with hulls,
heading, the leader, the desired slots and trails) and strip charts on the right (the
angles in deg, actual solid, reference dashed, over the last ``WINDOW`` s). Colours are
Okabe-Ito (colour-blind safe). A frame costs ~1-4 ms (Pillow rasterises the projected
polygons and lines; the history is converted incrementally, so the cost does not grow with
the episode).

Rendering never changes a trajectory: it reads the env's state, reference and history and
draws no random numbers.

Frame rate (``metadata["render_fps"]``): Gymnasium's convention (its MuJoCo envs assert it)
is one frame per env step, ``render_fps = 1 / dt``: ``RecordVideo`` calls ``render()`` after
every step and writes the frames at ``render_fps``, so that video plays in real time. The envs
follow it (:class:`RealTimeMetadata`: 100 fps for the cart-pole and the USV, 1000 fps for the
QTR and the hover at their default dt, and 1 / dt for any other dt). A 1 kHz video of every
step is heavy (RecordVideo keeps every frame in memory); :func:`record` samples frames every
k steps for a chosen ``fps`` (real time again: ``fps * k * dt = 1``) and :func:`save_gif`
writes them with Pillow (GIF delays are whole centiseconds and browsers clamp delays under
20 ms, so 20-50 fps GIFs).

Modules: :mod:`~smc_gym.render.canvas` (colours, fonts, :class:`Canvas`, :class:`Renderer`, the
env mixin :class:`RenderedEnv`, :class:`RealTimeMetadata`, :func:`record`, :func:`save_gif`),
:mod:`~smc_gym.render.charts` (strip charts, the generic tracking frame) and one module per
plant drawing: :mod:`~smc_gym.render.attitude` (QTR, hover), :mod:`~smc_gym.render.cartpole`,
:mod:`~smc_gym.render.usv`.
"""

from smc_gym.render.attitude import (
    ATT_NAMES,
    Camera,
    draw_attitude,
    draw_vehicle,
    euler_zyx,
    hover_model,
    qtr_model,
)
from smc_gym.render.canvas import (
    AXIS_COLORS,
    BG,
    BLACK,
    BLUE,
    DEG,
    FRAME_SIZE,
    GREEN,
    GREY,
    LIGHT,
    OKABE_ITO,
    ORANGE,
    PURPLE,
    SKY,
    TRAIL,
    VERMILLION,
    WINDOW,
    YELLOW,
    Canvas,
    RealTimeMetadata,
    RenderedEnv,
    Renderer,
    Series,
    font,
    fps_of,
    record,
    save_gif,
)
from smc_gym.render.cartpole import draw_cartpole
from smc_gym.render.charts import attitude_charts, draw_tracking, strip_chart
from smc_gym.render.usv import HULL, draw_usv

__all__ = [
    "ATT_NAMES", "AXIS_COLORS", "BG", "BLACK", "BLUE", "DEG", "FRAME_SIZE", "GREEN", "GREY", "HULL", "LIGHT",
    "OKABE_ITO", "ORANGE", "PURPLE", "SKY", "TRAIL", "VERMILLION", "WINDOW", "YELLOW",
    "Camera", "Canvas", "RealTimeMetadata", "RenderedEnv", "Renderer", "Series",
    "attitude_charts", "draw_attitude", "draw_cartpole", "draw_tracking", "draw_usv", "draw_vehicle",
    "euler_zyx", "font", "fps_of", "hover_model", "qtr_model", "record", "save_gif", "strip_chart",
]
