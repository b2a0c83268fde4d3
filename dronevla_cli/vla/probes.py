"""Auxiliary probes that speed up TinyVLA's training; used in training only, never shipped.

    probes = TrainingProbes(data, model.cfg, margin_weight=0.5, identity_weight=0.5)
    aux, parts = probes(v, t, z, frame_indices)     # added to the classifier's loss

The Open/Close label says only which side of the capture zone's edge a frame is on, and only when
the prompt names the object in view. The sim knows much more about each frame, and linear probes
on the model's latents turn that into dense targets:
- `fused_margin`: the fused latent regresses the named object's capture-zone margin (clipped, in
  cm): how far in or out, not only which side.
- `vision_margin`: the image latent alone regresses the approached object's margin (frames where
  the prompt names that object, so the recorded margin is its own).
- `text_identity`: the text latent names which object of the world the prompt means.
- `vision_identity`: the image latent names which object the approach is to (not for occluded
  approaches, where another object stands in front).
The first two teach geometry, the last two grounding; the head then only has to match them.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F  # noqa: N812
from torch import nn

CM = 0.01  # margins are regressed in cm, so their loss is on the scale of the classifier's
# Episode kinds whose named object is the one approached (its recorded margin is the approached one's).
OWN_MARGIN_KINDS = ("approach", "offset", "occluded", "flight")


class TrainingProbes(nn.Module):
    """Linear probes on the vision latent v, the text latent t and the fused latent z."""

    def __init__(self, data: dict, cfg, margin_weight: float, identity_weight: float,
                 margin_clip_m: tuple[float, float] = (-0.06, 0.04)):  # fmt: skip
        super().__init__()
        self.margin_weight, self.identity_weight = float(margin_weight), float(identity_weight)
        kinds = np.asarray(data["kind"], dtype=object)
        margin = np.clip(np.asarray(data["margin_m"], dtype=np.float32), *margin_clip_m) / CM
        known = np.isfinite(margin)  # NaN: the named object's margin is not known (prompt swaps)
        margin = np.nan_to_num(margin).astype(np.float32)
        self.register_buffer("margin", torch.from_numpy(margin), persistent=False)
        self.register_buffer("known_margin", torch.from_numpy(known), persistent=False)
        own = np.asarray([k in OWN_MARGIN_KINDS for k in kinds]) & known
        self.register_buffer("own_margin", torch.from_numpy(own), persistent=False)
        self.fused_margin = nn.Linear(3 * cfg.text_dim, 1)
        self.vision_margin = nn.Linear(cfg.vision_dim, 1)
        objects = data.get("objects")
        self.identity = bool(identity_weight > 0 and objects)
        if identity_weight > 0 and not objects:
            raise ValueError("identity probes need the dataset's object descriptions (meta/info.json)")
        if self.identity:
            index = {name: i for i, name in enumerate(objects)}
            named = np.asarray([index.get(x, -100) for x in data["named"]], dtype=np.int64)
            target = np.asarray([index.get(x, -100) for x in data["target"]], dtype=np.int64)
            target[kinds == "occluded"] = -100  # ignored by cross_entropy
            self.register_buffer("named", torch.from_numpy(named), persistent=False)
            self.register_buffer("target", torch.from_numpy(target), persistent=False)
            self.text_identity = nn.Linear(cfg.text_dim, len(objects))
            self.vision_identity = nn.Linear(cfg.vision_dim, len(objects))

    def forward(self, v: torch.Tensor, t: torch.Tensor, z: torch.Tensor,
                j: np.ndarray) -> tuple[torch.Tensor, dict[str, float]]:  # fmt: skip
        """(weighted auxiliary loss, each probe's loss) for the batch of frames `j`."""
        j = torch.from_numpy(np.asarray(j))
        parts: dict[str, torch.Tensor] = {}
        if self.margin_weight > 0:
            known = self.known_margin[j]
            if known.any():
                pred = self.fused_margin(z).float().squeeze(-1)
                parts["fused_margin"] = F.smooth_l1_loss(pred[known], self.margin[j][known])
            own = self.own_margin[j]
            if own.any():
                pred = self.vision_margin(v).float().squeeze(-1)
                parts["vision_margin"] = F.smooth_l1_loss(pred[own], self.margin[j][own])
        if self.identity:
            if (self.named[j] >= 0).any():
                parts["text_identity"] = F.cross_entropy(self.text_identity(t).float(), self.named[j])
            if (self.target[j] >= 0).any():
                parts["vision_identity"] = F.cross_entropy(self.vision_identity(v).float(), self.target[j])
        total = z.new_zeros((), dtype=torch.float32)
        for k, loss in parts.items():
            total = total + (self.margin_weight if k.endswith("margin") else self.identity_weight) * loss
        return total, {k: float(v.detach()) for k, v in parts.items()}
