"""ACT: CVAE encoder -> z; per-camera ResNet-18 tokens + proprio + z -> transformer -> k actions.

Follows the ACT paper / tonyzhaozh/act detr_vae.py with two deliberate differences:
- the head reads the LAST of the decoder layers (ACT's code reads the first, issues #10/#52);
- one ResNet-18 per camera (the paper; ACT's code shares backbones[0]; `shared_backbone: true`
  does so too), and a learned camera embedding is added to the 2D sine positions so the encoder
  can tell the cameras apart.
Loss: L1 over the non-padded chunk entries + kl_weight * KL(q(z|a, qpos) || N(0, I)).
With `hold_dims` (off in ACT) a second head predicts where the chunk is at rest for good, and the
policy latches those dims once it predicts the current step so (see `ACTConfig.hold_dims`).
"""

from __future__ import annotations

from typing import Any

import torch
from torch import Tensor, nn

from corract.config import InferenceConfig
from corract.nn.resnet import ResNetBackbone
from corract.nn.transformer import Decoder, Encoder, sine_1d, sine_2d
from corract.policies.act.config import ACT_RECIPE, ACTConfig
from corract.policies.base import Policy, PolicyFeatures
from corract.policies.registry import register_policy

Feats = dict[str, Tensor]


@register_policy("act", ACTConfig, ACT_RECIPE)
class ACTPolicy(Policy):
    name = "act"

    def __init__(
        self,
        config: ACTConfig,
        features: PolicyFeatures | dict[str, Any],
        stats: dict[str, Any] | None,
        inference: InferenceConfig | None = None,
    ) -> None:
        super().__init__(config, features, stats, inference)
        c, f = config, self.features
        d, k = c.d_model, f.chunk_size
        self.backbones = nn.ModuleDict(
            {
                key: ResNetBackbone(c.backbone_layers, c.backbone_norm, c.backbone_weights)
                for key in (("shared",) if c.shared_backbone else f.cameras)
            }
        )
        bb = self.backbone_for(f.cameras[0])
        self.feat_hw = bb.output_hw(f.image_height, f.image_width)
        self.input_proj = nn.Conv2d(bb.num_channels, d, 1)
        self.cam_embed = nn.Parameter(torch.randn(len(f.cameras), d) * 0.02)
        self.register_buffer("img_pos", sine_2d(*self.feat_hw, d), persistent=False)  # (hw, d)
        self.state_proj = nn.Linear(self.state_input_dim, d)  # qpos [+ step, state_velocity]
        self.latent_out_proj = nn.Linear(c.latent_dim, d)
        self.extra_pos = nn.Embedding(2, d)  # positions of the [z, proprio] tokens
        args = (d, c.n_heads, c.dim_feedforward, c.dropout, c.pre_norm)
        self.encoder = Encoder(c.n_encoder_layers, *args)
        self.decoder = Decoder(c.n_decoder_layers, *args)
        if c.query_pos == "learned":
            self.query_embed = nn.Parameter(torch.randn(k, d) * 0.02)
        else:
            self.register_buffer("query_embed", sine_1d(k, d), persistent=False)  # (k, d)
        self.head = nn.Linear(d, f.action_dim)
        self.hold_dims = tuple(int(i) for i in c.hold_dims)
        if any(i >= f.action_dim for i in self.hold_dims):
            raise ValueError(
                f"hold_dims: expected action dims in [0, {f.action_dim}), got {list(c.hold_dims)}"
            )
        # what the data module serves as the hold head's targets (None: no hold head)
        self.hold_label = (self.hold_dims, float(c.hold_rest_rad)) if self.hold_dims else None
        self.hold_head = nn.Linear(d, 1) if self.hold_dims else None
        self._held: Tensor | None = None  # (B, len(hold_dims)) latched targets, NaN: not yet
        # CVAE encoder over [CLS, proprio, a_t .. a_{t+k-1}]
        self.vae_cls = nn.Parameter(torch.randn(1, d) * 0.02)
        self.vae_state_proj = nn.Linear(f.state_dim, d)
        self.vae_action_proj = nn.Linear(f.action_dim, d)
        self.vae_encoder = Encoder(c.n_vae_encoder_layers, *args)
        self.vae_latent_proj = nn.Linear(d, 2 * c.latent_dim)
        self.register_buffer("vae_pos", sine_1d(k + 2, d), persistent=False)  # (k+2, d)

    # ----- pieces ----------------------------------------------------------------------------
    def encode_latent(
        self, qpos_n: Tensor, action_n: Tensor, is_pad: Tensor
    ) -> tuple[Tensor, Tensor]:
        """q(z | qpos, actions): (mu, logvar), each (B, latent)."""
        b = qpos_n.shape[0]
        tokens = torch.cat(
            (
                self.vae_cls.expand(b, 1, -1),
                self.vae_state_proj(qpos_n)[:, None],
                self.vae_action_proj(action_n),
            ),
            dim=1,
        )  # (B, 2 + k, d)
        pad = torch.cat((torch.zeros(b, 2, dtype=torch.bool, device=is_pad.device), is_pad), 1)
        out = self.vae_encoder(tokens, self.vae_pos.expand(b, -1, -1), pad)  # (B, 2 + k, d)
        mu, logvar = self.vae_latent_proj(out[:, 0]).chunk(2, dim=-1)
        return mu, logvar

    def backbone_for(self, cam: str) -> ResNetBackbone:
        return self.backbones["shared" if self.config.shared_backbone else cam]

    def run_backbones(self, jobs: list[tuple[str, Tensor]]) -> list[Tensor]:
        """[(camera, uint8 images (B_i, 3, H, W))] -> their features [(B_i, C, h, w)], in order.

        Frames that go through the same ResNet run as one batch: every frame when the backbone
        is shared, else each camera's frames (corract: current and previous of one camera).
        """
        groups: dict[int, list[int]] = {}
        for i, (cam, _) in enumerate(jobs):
            groups.setdefault(id(self.backbone_for(cam)), []).append(i)
        out: list[Tensor | None] = [None] * len(jobs)
        for idx in groups.values():
            x = torch.cat([jobs[i][1] for i in idx], dim=0)  # (sum B_i, 3, H, W)
            feats = self.backbone_for(jobs[idx[0]][0])(self.norm_image(x))  # (sum B_i, C, h, w)
            for i, f in zip(idx, feats.split([jobs[i][1].shape[0] for i in idx]), strict=True):
                out[i] = f
        return out  # type: ignore[return-value]

    def backbone_features(self, obs: dict[str, Any]) -> tuple[Feats, Feats]:
        """Current features per camera and previous-frame features (none for ACT)."""
        cams = self.features.cameras
        self.check_images(obs["images"], cams, "images")
        feats = self.run_backbones([(c, obs["images"][c]) for c in cams])
        return dict(zip(cams, feats, strict=True)), {}

    def extra_tokens(
        self, obs: dict[str, Any], cur: Feats, prev: Feats
    ) -> tuple[Tensor, Tensor] | None:
        """Tokens appended to the encoder input after the visual ones (corract: cost tokens)."""
        return None

    def decode(self, obs: dict[str, Any], z: Tensor) -> Tensor:
        """Observation + z (B, latent) -> normalised action chunk (B, k, D)."""
        return self.head(self.decode_hidden(obs, z))  # (B, k, D)

    def decode_hidden(self, obs: dict[str, Any], z: Tensor) -> Tensor:
        """Observation + z (B, latent) -> the decoder's outputs (B, k, d), one per chunk step."""
        cur, prev = self.backbone_features(obs)
        b = z.shape[0]
        tokens = [
            self.latent_out_proj(z)[:, None],
            self.state_proj(self.state_input(obs))[:, None],
        ]
        pos = [self.extra_pos.weight.unsqueeze(0).expand(b, -1, -1)]  # (B, 2, d)
        for i, cam in enumerate(self.features.cameras):
            tokens.append(self.input_proj(cur[cam]).flatten(2).transpose(1, 2))  # (B, hw, d)
            pos.append((self.img_pos + self.cam_embed[i]).unsqueeze(0).expand(b, -1, -1))
        extra = self.extra_tokens(obs, cur, prev)
        if extra is not None:
            tokens.append(extra[0])
            pos.append(extra[1])
        src = torch.cat(tokens, dim=1)  # (B, 2 + n_cam*hw [+ cost], d)
        src_pos = torch.cat(pos, dim=1)
        memory = self.encoder(src, src_pos)
        query_pos = self.query_embed.unsqueeze(0).expand(b, -1, -1)  # (B, k, d)
        return self.decoder(torch.zeros_like(query_pos), memory, src_pos, query_pos)  # (B, k, d)

    # ----- interface -------------------------------------------------------------------------
    def shifted(self, batch: dict[str, Any]) -> dict[str, Any]:
        """The batch with every sample's images shifted by -s..s pixels (`shift_pixels`)."""
        s = self.config.shift_pixels
        out = dict(batch)
        for key in ("images", "prev_images"):
            if key in batch:
                out[key] = dict(batch[key])
        for cam, img in batch["images"].items():
            b, _, h, w = img.shape  # (B, 3, H, W)
            dy, dx = torch.randint(-s, s + 1, (2, b, 1), device=img.device)  # (B, 1) each
            rows = (torch.arange(h, device=img.device) + dy).clamp(0, h - 1)  # (B, H)
            cols = (torch.arange(w, device=img.device) + dx).clamp(0, w - 1)  # (B, W)
            n = torch.arange(b, device=img.device)[:, None, None]
            for key in ("images", "prev_images"):
                if cam in out.get(key, {}):
                    x = batch[key][cam][n, :, rows[:, :, None], cols[:, None, :]]  # (B, H, W, 3)
                    out[key][cam] = x.permute(0, 3, 1, 2).contiguous()  # (B, 3, H, W)
        return out

    def compute_loss(self, batch: dict[str, Any]) -> dict[str, Tensor]:
        if self.training and self.config.shift_pixels > 0:
            batch = self.shifted(batch)
        action = batch["action"][:, : self.features.chunk_size]
        is_pad = batch["action_is_pad"][:, : self.features.chunk_size].bool()
        action_n = self.norm_action(action, batch["qpos"])
        mu, logvar = self.encode_latent(self.norm_qpos(batch["qpos"]), action_n, is_pad)
        z = mu + torch.randn_like(mu) * (0.5 * logvar).exp()  # reparameterisation
        hs = self.decode_hidden(batch, z)  # (B, k, d)
        pred = self.head(hs)  # (B, k, D)
        valid = (~is_pad).unsqueeze(-1).to(pred.dtype)  # (B, k, 1)
        l1 = ((pred - action_n).abs() * valid).sum() / (valid.sum() * pred.shape[-1]).clamp(min=1)
        kl = (-0.5 * (1 + logvar - mu.pow(2) - logvar.exp())).sum(-1).mean()
        loss = l1 + self.config.kl_weight * kl
        out = {"l1": l1.detach(), "kl": kl.detach()}
        if self.config.motion_weight > 0:
            motion = motion_l1(pred, action_n, valid)
            loss = loss + self.config.motion_weight * motion
            out["motion"] = motion.detach()
        if self.hold_head is not None:
            if "hold" not in batch:
                raise KeyError("hold: a policy with hold_dims needs the hold label of its chunks")
            logit = self.hold_head(hs)[..., 0]  # (B, k)
            target = batch["hold"][:, : self.features.chunk_size].to(logit.dtype)
            bce = nn.functional.binary_cross_entropy_with_logits(logit, target, reduction="none")
            hold = (bce * valid[..., 0]).sum() / valid.sum().clamp(min=1)
            loss = loss + self.config.hold_weight * hold
            out["hold"] = hold.detach()
            agree = ((logit > 0) == (target > 0.5)).to(valid.dtype) * valid[..., 0]
            out["hold_acc"] = (agree.sum() / valid.sum().clamp(min=1)).detach()
        return {"loss": loss, **out}

    @torch.no_grad()
    def predict_action_chunk(self, obs: dict[str, Any]) -> Tensor:
        b = obs["qpos"].shape[0]
        z = torch.zeros(b, self.config.latent_dim, device=obs["qpos"].device)  # z = 0 at inference
        hs = self.decode_hidden(obs, z)  # (B, k, d)
        chunk = self.unnorm_action(self.head(hs), obs["qpos"])  # (B, k, D)
        if self.hold_head is None:
            return chunk
        return self.latched(chunk, torch.sigmoid(self.hold_head(hs[:, 0])[:, 0]))  # p: (B,)

    def latched(self, chunk: Tensor, p_rest: Tensor) -> Tensor:
        """The chunk (B, k, D) with the hold dims kept at the targets of the first query whose
        current step was predicted at rest (`p_rest` (B,) > hold_threshold), per sample."""
        dims = list(self.hold_dims)
        b = chunk.shape[0]
        if self._held is None:
            self._held = torch.full((b, len(dims)), float("nan"), dtype=chunk.dtype)
        if self._held.shape[0] != b:
            raise RuntimeError(
                f"policy {self.name}: a hold latched over a batch of {self._held.shape[0]} got "
                f"a batch of {b}; call reset() at the start of every episode"
            )
        fresh = torch.isnan(self._held[:, 0]) & (p_rest.cpu() > self.config.hold_threshold)
        self._held[fresh] = chunk[fresh.to(chunk.device), 0][:, dims].cpu()  # this step's targets
        held = ~torch.isnan(self._held[:, 0])  # (B,)
        out = chunk.clone()
        if bool(held.any()):
            rows = held.to(chunk.device)
            for j, d in enumerate(dims):  # (n_held, 1) over the chunk's k steps
                out[rows, :, d] = self._held[held, j].to(chunk)[:, None]
        return out

    def reset(self) -> None:
        super().reset()
        self._held = None  # no hold latched: a new episode


def motion_l1(pred: Tensor, target: Tensor, valid: Tensor) -> Tensor:
    """L1 between the step-to-step differences of predicted and demonstrated chunks (B, k, D),
    over pairs of steps that are both valid (`valid` (B, k, 1)).

    Why: a held target comes to rest only if the chunk stops moving, and a drift of 10 mrad/s is
    a few hundredths of a normalised unit over a 2-s chunk, lost in the position L1; an L1 on the
    differences gives each step's motion a gradient of its own (L1's gradient does not shrink
    with the error).
    """
    d_pred = pred[:, 1:] - pred[:, :-1]  # (B, k-1, D)
    d_true = target[:, 1:] - target[:, :-1]
    both = valid[:, 1:] * valid[:, :-1]  # (B, k-1, 1)
    return ((d_pred - d_true).abs() * both).sum() / (both.sum() * pred.shape[-1]).clamp(min=1)
