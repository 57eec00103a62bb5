"""Script a path (§3 of Schödl & Essa, NIPS 2000): build a small project from the
synthetic fish, then let beam search find the sample sequence that swims round
a rectangle, and render it with the path and the trajectory drawn in.

    python examples/script_a_path.py [FOLDER]      # default ./example-project

Writes FOLDER/out/rectangle.json (the Sequence JSON), FOLDER/out/rectangle.png
(path vs trajectory, cost per frame) and FOLDER/out/rectangle.mp4.
"""
from __future__ import annotations

from _project import ensure, folder_argument

import videosprites as vs

#: Corners of the path in output pixels (x right, y down) on the 320×240 canvas.
RECTANGLE = "40,50 280,50 280,190 40,190 40,50"


def main() -> None:
    folder = ensure(folder_argument("example-project"))
    sequence = folder / "out" / "rectangle.json"
    # A 5,000-wide beam is plenty for 400 samples (the paper's 50,000 is the CLI default).
    doc = vs.script_path(folder, RECTANGLE, sequence, beam=5_000)
    m = doc["measures"]
    print(f"{m['frames']} frames, finished: {m['finished']}; deviation from the path max "
          f"{m['max_deviation_bl']:.2f}, mean {m['mean_deviation_bl']:.3f} body lengths; "
          f"{m['non_natural']} jumps, {100 * m['jump_visibility']:.0f} % of them visible")
    for warning in doc["warnings"]:
        print("warning:", warning)
    video = vs.render_project(folder, folder / "out" / "rectangle.mp4", sequence=sequence, overlay=True)
    print(f"wrote {sequence}, {sequence.with_suffix('.png')} and {video}")


if __name__ == "__main__":
    main()
