"""How well an encoder's likeness to the goal image ranks the agent's frontier, against G_D:
while the agent runs val episodes (driven by its own G_D, as in
`check_distance_on_agent_maps.py`), every G_D decision is scored for G_D and, for each
encoder given, for two cues of the goal's direction: the cosine similarity to the goal image
of the whole view each frontier spot was added from ("view"), and of the part of that view
within +-30 degrees of the spot's bearing ("crop"), alone and added to G_D's prediction as
z-scores (``G_D - w z(crop)``); and the agent's own G_T switch on the view each spot was
added from ("switch": how much G_T believes the goal in sight that way), alone and as
``G_D - w z(switch)``. Ground truth scores them; nothing here is given to the agent.

    python tools/probe_goal_cues.py --encoders '[A/network.pt, B/network.pt]' --config conf/eval/nrns.yaml \
        --evaluation.episodes runs/episodes/apartment_val/episodes.json.gz --evaluation.per_setting 10 \
        [the overrides of nrns eval run]

The probe sees each expansion's frame by wrapping the agent's expansion and its map's
`add_frontier` for the length of the run (a diagnostic; the agent is unchanged).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))

import check_distance_on_agent_maps as agent_maps  # noqa: E402

from nrns.agent.modules import OracleDistance  # noqa: E402
from nrns.agent.nrns_agent import NRNSAgent  # noqa: E402
from nrns.agent.topomap import TopologicalMap  # noqa: E402
from nrns.models.encoder import encode_frames, inference_encoder  # noqa: E402
from nrns.models.encoder_config import EncoderConfig  # noqa: E402

CROP_HALF_DEG = 30.0
WEIGHTS = (0.5, 1.0, 2.0)


def crop_toward(rgb: np.ndarray, bearing: float, hfov_deg: float = 120.0) -> np.ndarray:
    """The columns of ``rgb`` within `CROP_HALF_DEG` of ``bearing`` (radians, left positive)."""
    width = rgb.shape[1]
    focal = (width / 2) / math.tan(math.radians(hfov_deg / 2))
    edge = math.radians(hfov_deg / 2 - 0.1)

    def column(angle: float) -> int:
        return int(round(width / 2 - focal * math.tan(max(-edge, min(edge, angle)))))

    left = max(0, column(bearing + math.radians(CROP_HALF_DEG)))
    right = max(left + 1, min(width, column(bearing - math.radians(CROP_HALF_DEG))))
    return np.ascontiguousarray(rgb[:, left:right])


def cosine(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.dot(a, b) / max(np.linalg.norm(a) * np.linalg.norm(b), 1e-12))


def score(order: np.ndarray, true: np.ndarray) -> tuple[float, float, float]:
    """(hit, chance, regret) of picking the lowest of ``order`` (ties share the pick)."""
    closest = true <= true.min() + 1e-6
    picked = order <= order.min()
    return (picked & closest).sum() / picked.sum(), closest.mean(), true[picked].mean() - true.min()


def main() -> None:
    argv = sys.argv[1:]
    at = argv.index("--encoders")
    paths = [p.strip() for p in argv[at + 1].strip("[]").split(",") if p.strip()]
    del argv[at : at + 2]
    encoders = [EncoderConfig(checkpoint=Path(p), input_height=48, input_width=64) for p in paths]
    state, decisions = {}, []

    def encode(rgb) -> list[np.ndarray]:
        with torch.inference_mode():
            return [encode_frames(inference_encoder(e), torch.as_tensor(rgb)[None]).numpy()[0] for e in encoders]

    reset, expand, add_frontier = NRNSAgent.reset, NRNSAgent._expand_and_decide, TopologicalMap.add_frontier

    def probed_reset(self, goal_image):
        state["goal"] = encode(goal_image)
        return reset(self, goal_image)

    def probed_expand(self, observation):
        state["rgb"], state["view"] = observation.rgb, encode(observation.rgb)
        state["switch"] = self.target(self._encode(observation.rgb), self.goal_feature, observation).switch
        return expand(self, observation)

    def probed_add_frontier(self, parent, bearing, seen_from=None):
        node = add_frontier(self, parent, bearing, seen_from)
        spot = self.nodes[node]
        if not spot.explored and not hasattr(spot, "cues"):
            spot.cues = (state["view"], encode(crop_toward(state["rgb"], bearing)), state["switch"])
        return node

    build = agent_maps.ScoredDistance.build

    def probed_build(self, context):
        drive, truth = build(self, context), OracleDistance().build(context)

        def distance(topomap, goal_feature):
            predicted, true = drive(topomap, goal_feature), truth(topomap, goal_feature)
            spots = [
                i for i, n in enumerate(topomap.nodes) if not n.explored and np.isfinite(true[i]) and hasattr(n, "cues")
            ]
            if len(spots) >= 2:
                cues = [topomap.nodes[i].cues for i in spots]
                decisions.append(
                    {
                        "pred": predicted[spots],
                        "true": true[spots],
                        "view": np.array(
                            [[cosine(v[k], state["goal"][k]) for k in range(len(encoders))] for v, _, _ in cues]
                        ),
                        "crop": np.array(
                            [[cosine(c[k], state["goal"][k]) for k in range(len(encoders))] for _, c, _ in cues]
                        ),
                        "switch": np.array([switch for _, _, switch in cues]),
                    }
                )
            return predicted

        return distance

    NRNSAgent.reset, NRNSAgent._expand_and_decide = probed_reset, probed_expand
    TopologicalMap.add_frontier, agent_maps.ScoredDistance.build = probed_add_frontier, probed_build
    sys.argv = [sys.argv[0], *argv]
    agent_maps.main()

    def z(values: np.ndarray) -> np.ndarray:
        return (values - values.mean()) / (values.std() + 1e-9)

    rows = {"G_D (driver)": lambda d: d["pred"], "G_T switch of the view": lambda d: -d["switch"]}
    for w in WEIGHTS:
        rows[f"G_D - {w} z(switch)"] = lambda d, w=w: d["pred"] - w * z(d["switch"])
    for k, path in enumerate(paths):
        rows[f"{path}: view"] = lambda d, k=k: -d["view"][:, k]
        rows[f"{path}: crop"] = lambda d, k=k: -d["crop"][:, k]
        for w in WEIGHTS:
            rows[f"{path}: G_D - {w} z(crop)"] = lambda d, k=k, w=w: d["pred"] - w * z(d["crop"][:, k])
    print(f"\n{len(decisions)} decisions among frontier spots")
    print("| cue | rank accuracy | chance | regret (m) |\n|---|---|---|---|")
    for name, order in rows.items():
        hits, chance, regret = np.mean([score(order(d), d["true"]) for d in decisions], axis=0)
        print(f"| {name} | {hits:.3f} | {chance:.3f} | {regret:.2f} |")


if __name__ == "__main__":
    main()
