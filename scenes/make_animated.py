"""Write the animated gallery scene: a small sphere lamp moving through fog, time-sampled in USD.

    python scenes/make_animated.py        # scenes/lamp_through_fog.usda

Eight frames (time codes 1 to 8, 24 fps): the lamp's translate is authored at
every frame, so each frame is a distinct lighting of the same fog. Kept small
(128x72) so that ``warpmedia render scenes/lamp_through_fog.usda --frames 1:8``
takes seconds on one core; pass --resolution for larger frames. The authoring
conventions are those of make_gallery.py (metres, Y up, MaterialX media).
"""

import os
import sys

from pxr import Gf, UsdGeom, UsdLux

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from make_gallery import camera, floor, global_fog, new_stage, surface_material  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
FRAMES = range(1, 9)


def lamp_through_fog(path):
    stage, settings = new_stage(path, 128, 72)
    stage.SetStartTimeCode(FRAMES[0])
    stage.SetEndTimeCode(FRAMES[-1])
    stage.SetTimeCodesPerSecond(24)
    stage.GetRootLayer().documentation = "A sphere lamp moving left to right through fog above a floor (frames 1-8, time-sampled translate)."
    camera(stage, settings, eye=(0.0, 1.4, 6.0), target=(0.0, 1.1, 0.0))
    floor(stage, material=surface_material(stage, "/World/Materials/Floor", (0.6, 0.6, 0.6)))
    lamp = UsdLux.SphereLight.Define(stage, "/World/Lamp")
    lamp.CreateRadiusAttr(0.12)
    lamp.CreateIntensityAttr(200.0)
    lamp.CreateColorAttr(Gf.Vec3f(1.0, 0.85, 0.6))
    move = UsdGeom.Xformable(lamp.GetPrim()).AddTranslateOp()
    for i, frame in enumerate(FRAMES):
        x = -2.0 + 4.0 * i / (len(FRAMES) - 1)
        move.Set(Gf.Vec3d(x, 1.2 + 0.3 * (i % 2), 0.0), frame)
    global_fog(stage, absorption=(0.04, 0.04, 0.04), scattering=(0.2, 0.2, 0.2), anisotropy=0.3)
    return stage


def main():
    path = os.path.join(HERE, "lamp_through_fog.usda")
    stage = lamp_through_fog(path)
    stage.Save()
    print(path)


if __name__ == "__main__":
    main()
