"""Run one render in a fresh process and print JSON: compile time, render time, peak memory.

Used by the render benchmark to time cold and warm starts (WARP_CACHE_PATH) and
to measure peak resident memory, which only a fresh process shows.
"""

import json
import resource
import sys
import time

t_start = time.perf_counter()


def main():
    kind, size, technique = sys.argv[1], int(sys.argv[2]), sys.argv[3]
    import warp as wp

    wp.config.quiet = True
    import warpmedia as wm
    from render_scenes_bench import big_mesh_scene, fog_scene

    t_import = time.perf_counter() - t_start
    scene = fog_scene(size) if kind == "fog" else big_mesh_scene(size)
    t0 = time.perf_counter()
    r = wm.Renderer(scene, technique=technique)
    t_upload = time.perf_counter() - t0
    r.compile()
    img = r.render(spp=2)
    print(json.dumps({
        "import": t_import, "upload": t_upload, "compile": r.timings["compile"], "render": r.timings["render"],
        "first_image_seconds": time.perf_counter() - t_start, "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "triangles": r.scene.triangle_count, "mean": float(img.mean()),
    }))


if __name__ == "__main__":
    main()
