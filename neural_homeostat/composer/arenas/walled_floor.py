"""A flat floor enclosed by four walls (SPEC 2). Walls collide but are never sensed."""

from __future__ import annotations

from dm_control import composer

_GROUND_RGB = ((0.35, 0.42, 0.35), (0.28, 0.34, 0.28))
_WALL_RGBA = (0.55, 0.55, 0.6, 1.0)


def add_walls(root, half_size: float, height: float, thickness: float) -> list:
    """Adds four box walls whose inner faces stand at +-``half_size``, in metres."""
    walls = []
    reach = half_size + thickness
    for name, pos, size in (
            ("north", (0, reach, height), (reach, thickness, height)),
            ("south", (0, -reach, height), (reach, thickness, height)),
            ("east", (reach, 0, height), (thickness, reach, height)),
            ("west", (-reach, 0, height), (thickness, reach, height))):
        walls.append(root.worldbody.add("geom", name=f"wall_{name}", type="box",
                                        pos=pos, size=size, rgba=_WALL_RGBA))
    return walls


def add_lighting_and_cameras(root, half_size: float) -> None:
    """Skybox, a headlight and two fixed cameras looking over the arena."""
    root.asset.add("texture", name="skybox", type="skybox", builtin="gradient",
                   rgb1=(0.4, 0.6, 0.8), rgb2=(0.0, 0.0, 0.0), width=64, height=64)
    root.visual.headlight.set_attributes(ambient=(0.4, 0.4, 0.4),
                                         diffuse=(0.8, 0.8, 0.8),
                                         specular=(0.1, 0.1, 0.1))
    root.worldbody.add("light", name="sun", pos=(0, 0, 4 * half_size),
                       dir=(0, 0, -1), directional=True)
    # A steep oblique view: a camera looking straight down renders black here.
    root.worldbody.add("camera", name="overview", pos=(0, -1.55 * half_size,
                                                       1.7 * half_size),
                       xyaxes=(1, 0, 0, 0, 0.74, 0.67))


class WalledFloor(composer.Arena):
    """A square floor with walls at +-``wall_distance`` metres."""

    def _build(self, name: str = "walled_floor", wall_distance: float = 7.0,
               wall_height: float = 0.5, wall_thickness: float = 0.1) -> None:
        super()._build(name=name)
        if not wall_distance > 0:
            raise ValueError(f"wall_distance must be > 0 metres, got {wall_distance}")
        self._size = wall_distance
        root = self._mjcf_root
        root.asset.add("texture", name="grid", type="2d", builtin="checker",
                       rgb1=_GROUND_RGB[0], rgb2=_GROUND_RGB[1], width=300,
                       height=300)
        root.asset.add("material", name="grid", texture="grid", texrepeat=(1, 1),
                       texuniform=True, reflectance=0.1)
        self._ground = root.worldbody.add(
            "geom", name="ground", type="plane", material="grid",
            size=(wall_distance, wall_distance, 0.25))
        self._walls = add_walls(root, wall_distance, wall_height, wall_thickness)
        add_lighting_and_cameras(root, wall_distance)

    @property
    def ground_geoms(self) -> tuple:
        return (self._ground,)

    @property
    def wall_distance(self) -> float:
        """Distance from the centre to each wall's inner face, in metres."""
        return self._size

    def ground_height(self, xy) -> float:
        """Height of the ground under ``xy``, in metres: 0 for a flat floor."""
        del xy
        return 0.0

    def regenerate(self, random_state) -> None:
        """A flat floor has nothing to redraw."""
        del random_state
