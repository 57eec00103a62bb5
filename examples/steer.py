"""Steer the sprite (§4 of Schödl & Essa, NIPS 2000) from Python: value tables
for 8 compass directions with a 5-transition response delay, a Controller that
picks one sample per frame under a command, a rendered video of the session and
the self-contained web player.

    python examples/steer.py [FOLDER]      # default ./example-project

Uses the project of examples/script_a_path.py when FOLDER has one, else builds
it. Writes FOLDER/out/steer-api.mp4 and FOLDER/out/player/ (open index.html).
"""
from __future__ import annotations

import numpy as np
from _project import ensure, folder_argument

import videosprites as vs
from videosprites.render.blend import DEFAULT_BLEND
from videosprites.similarity.graph import TransitionGraph, synthesis_graph
from videosprites.render.compose import render_sequence
from videosprites.motion.steer_quality import steering_measures

#: The session: (command, frames); None = no command (the clip's own motion).
SCRIPT = [("E", 60), ("N", 45), ("W", 60), (None, 30), ("SE", 60)]


def main() -> None:
    folder = ensure(folder_argument("example-project"))
    lib = vs.SpriteLibrary.load(folder / "sprites.h5")
    trained = TransitionGraph.load(folder / "transitions.h5")
    graph = synthesis_graph(trained, lib.has_next())  # no i→i, no back-steps, a cost per jump
    tables = vs.build_tables(graph, lib.velocity, directions=8, lead_steps=5)  # eq. (2), §4.1
    controller = vs.Controller(lib, graph, tables)                        # greedy choices
    samples, positions, command = [], [], []
    for name, frames in SCRIPT:
        for _ in range(frames):
            sample, xy = controller.step(name)      # xy: centroid, screen px, y down, wrapped
            samples.append(sample)
            positions.append(xy)
            command.append(tables.index(name))
    m = steering_measures(lib, trained, np.array(samples), np.array(positions), np.array(command),
                          tables.unit, canvas=controller.canvas, names=tables.directions)
    print(f"{m['frames']} frames: mean cosine to the command {m['mean_cosine']:.2f} from "
          f"{m['fixed_delay']} frames after each change, mean natural run {m['mean_natural_run']:.1f} "
          f"frames, {100 * m['loop_frame_share']:.0f} % in short loops, {m['dead_ends']} dead ends")
    video = render_sequence(lib, samples, positions, folder / "out" / "steer-api.mp4", blend=DEFAULT_BLEND)
    index = vs.export_player(lib, graph, tables, folder / "out" / "player")
    print(f"wrote {video}; open {index.resolve().as_uri()} and steer with the arrow keys")


if __name__ == "__main__":
    main()
