"""MuJoCo Warp vs MuJoCo C: contacts of a sphere with a heightfield that has a margin.

Standalone (numpy, mujoco, warp-lang, mujoco-warp); runs on warp's CPU device:

    python repro_hfield_margin.py            # margin 0.01 on each geom (0.02 the pair)
    python repro_hfield_margin.py 0          # no margin: the two agree

A free sphere of radius 0.1 m is held at gaps g above a flat heightfield (and above
a plane, for comparison); one mj_forward and one mujoco_warp.forward per gap. MuJoCo C
reports the contact distance g and the point halfway across the gap; MuJoCo Warp
reports, for the heightfield only, g - 1.5 * margin (the pair's) and a point
margin / 4 higher; both find contacts while g < margin.
"""

import sys

import mujoco
import numpy as np
import warp as wp

wp.config.quiet = True  # before mujoco_warp initialises warp
import mujoco_warp as mjw  # noqa: E402

MARGIN = float(sys.argv[1]) if len(sys.argv) > 1 else 0.01
XML = f"""
<mujoco>
  <asset>
    <hfield name="flat" nrow="3" ncol="3" size="1 1 0.5 0.1"
            elevation="0 0 0  0 0 0  0 0 0"/>
  </asset>
  <worldbody>
    <geom name="ground" type="{{ground}}" {{asset}} size="1 1 0.1" margin="{MARGIN}"/>
    <body name="ball" pos="0 0 1">
      <freejoint/>
      <geom type="sphere" size="0.1" margin="{MARGIN}"/>
    </body>
  </worldbody>
</mujoco>
"""
SURFACE = {"hfield": 0.0, "plane": 0.0}  # the top of the ground under the ball, m


def contacts(model, data):
    return [(c.dist, c.pos[2]) for c in data.contact[:data.ncon]]


def main():
    print(f"mujoco {mujoco.__version__}, mujoco_warp {mjw.__version__}, warp "
          f"{wp.__version__}; margin {MARGIN} m per geom, {2 * MARGIN} m the pair")
    for ground in ("plane", "hfield"):
        asset = 'hfield="flat"' if ground == "hfield" else ""
        model = mujoco.MjModel.from_xml_string(XML.format(ground=ground, asset=asset))
        data = mujoco.MjData(model)
        with wp.ScopedDevice("cpu"):
            m = mjw.put_model(model)
            d = mjw.put_data(model, data, nconmax=16, njmax=64)
        print(f"\n{ground}: gap g [m] | MuJoCo C dist, z of point | MuJoCo Warp dist, z")
        for gap in (-0.005, 0.0, 0.01, 0.015, 0.019, 0.025, 0.035):
            data.qpos[2] = SURFACE[ground] + 0.1 + gap
            mujoco.mj_forward(model, data)
            with wp.ScopedDevice("cpu"):
                d.qpos.assign(data.qpos[None].astype(np.float32))
                mjw.forward(m, d)
            n = int(d.nacon.numpy()[0])
            warp = list(zip(d.contact.dist.numpy()[:n], d.contact.pos.numpy()[:n, 2]))
            fmt = lambda cs: ", ".join(f"{a:+.4f} @ {z:.4f}" for a, z in cs) or "none"
            print(f"  {gap:+.3f} | {fmt(contacts(model, data)):<22} | {fmt(warp)}")


if __name__ == "__main__":
    main()
