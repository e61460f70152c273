"""The LiCS Transformer and the ablation networks (MLP, RNN, LSTM), all behind one :class:`ModelConfig`.

Every network maps a LiDAR scan and the normalised local goal to a normalised action::

    scan: (B, H) ranges in metres, already cleaned (finite); clipped to ``laser_clip`` and divided by it inside
    goal: (B, 2) unit vector P̂g of the local goal in base_link
    out:  (B, 2) (v / max_v, ω / max_w)

so an exported graph (ONNX, TorchScript) needs nothing but the cleaned, resampled ranges and the goal.

The Transformer (paper §II-B): the scan is cut into ``patches`` patches of ``H / patches`` consecutive beams,
each embedded linearly to ``d_model`` plus a trainable positional embedding (no class token); an encoder of
``enc_layers`` self-attention layers; a decoder whose single query is the linearly embedded local goal (no
positional encoding, no masked self-attention: one query needs none) and whose ``dec_layers`` layers are
encoder–decoder cross-attention + feed-forward; a linear head to ``(v, ω)``. About 128k parameters by default.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any, Dict, Tuple

import torch
import torch.nn.functional as F
from torch import nn

from lics.learning import fused

__all__ = [
    "ARCHS",
    "ModelConfig",
    "ModelError",
    "LicsTransformer",
    "MlpPolicyNet",
    "RecurrentPolicyNet",
    "build_model",
    "count_parameters",
]

ARCHS = ("transformer", "mlp", "rnn", "lstm")


# How attention is computed in eager mode: "sdpa" (torch's fused scaled_dot_product_attention), "matmul"
# (explicit matmul + softmax; always used when tracing for export) or "hybrid" (matmul for the single-query
# cross-attention, sdpa for self-attention). Same maths; on the 2-core CPU all three train within noise.
ATTENTION_KERNEL = "sdpa"


class ModelError(ValueError):
    """An inconsistent model configuration."""


@dataclass
class ModelConfig:
    """Hyper-parameters of every architecture (fields an architecture does not use are ignored).

    Attributes:
        arch: ``transformer`` (LiCS), ``mlp``, ``rnn`` or ``lstm``.
        beams: H, the number of scan beams the network takes.
        laser_clip: ranges are clipped to this distance (m) and divided by it.
        patches: N, the number of patches the scan is cut into (D = H / N beams each).
        d_model: embedding width of the Transformer.
        heads: attention heads.
        enc_layers: Transformer encoder layers.
        dec_layers: Transformer decoder (cross-attention) layers.
        ffn: feed-forward width inside each Transformer layer.
        dropout: dropout probability in training (embeddings, residual branches, FFN hidden layer).
        attn_dropout: dropout on the attention weights (off by default: on a CPU it costs ~30 % of the training
            step, because it forces the unfused attention kernel).
        norm_first: pre-norm residual blocks (more stable to train than post-norm at this depth).
        mlp_hidden: widths of the MLP's hidden layers.
        rnn_hidden: hidden size of the RNN / LSTM.
        rnn_layers: stacked recurrent layers.
    """

    arch: str = "transformer"
    beams: int = 720
    laser_clip: float = 5.0  # m
    patches: int = 36
    d_model: int = 32
    heads: int = 4
    enc_layers: int = 3
    dec_layers: int = 3
    ffn: int = 256
    dropout: float = 0.2
    attn_dropout: float = 0.0
    norm_first: bool = True
    mlp_hidden: Tuple[int, ...] = (160, 160)
    rnn_hidden: int = 96
    rnn_layers: int = 2

    @property
    def patch_size(self) -> int:
        """D, beams per patch."""
        return self.beams // self.patches

    def check(self) -> ModelConfig:
        """Raises :class:`ModelError` on inconsistent values; returns ``self``."""
        if self.arch not in ARCHS:
            raise ModelError("arch=%r is not one of %s" % (self.arch, ", ".join(ARCHS)))
        if self.beams <= 0 or self.patches <= 0 or self.beams % self.patches:
            raise ModelError("beams=%d must be a positive multiple of patches=%d" % (self.beams, self.patches))
        if not (self.laser_clip > 0 and math.isfinite(self.laser_clip)):
            raise ModelError("laser_clip=%r must be a positive distance in metres" % (self.laser_clip,))
        if self.d_model <= 0 or self.heads <= 0 or self.d_model % self.heads:
            raise ModelError("d_model=%d must be a positive multiple of heads=%d" % (self.d_model, self.heads))
        if self.enc_layers < 0 or self.dec_layers < 1 or self.ffn <= 0:
            raise ModelError(
                "need enc_layers >= 0, dec_layers >= 1, ffn > 0 (got %d, %d, %d)"
                % (self.enc_layers, self.dec_layers, self.ffn)
            )
        if not (0.0 <= self.dropout < 1.0 and 0.0 <= self.attn_dropout < 1.0):
            raise ModelError("dropout=%r, attn_dropout=%r must be in [0, 1)" % (self.dropout, self.attn_dropout))
        if not self.mlp_hidden or any(int(h) <= 0 for h in self.mlp_hidden):
            raise ModelError("mlp_hidden=%r must be a non-empty list of positive widths" % (self.mlp_hidden,))
        if self.rnn_hidden <= 0 or self.rnn_layers <= 0:
            raise ModelError("rnn_hidden and rnn_layers must be positive")
        return self

    def to_dict(self) -> Dict[str, Any]:
        """Plain types only (stored in checkpoints loaded with ``weights_only=True``)."""
        d = asdict(self)
        d["mlp_hidden"] = [int(h) for h in self.mlp_hidden]
        return d

    @classmethod
    def from_dict(cls, d: Dict[str, Any]) -> ModelConfig:
        """Inverse of :meth:`to_dict`; unknown keys raise :class:`ModelError`."""
        known = {f.name for f in fields(cls)}
        extra = sorted(set(d) - known)
        if extra:
            raise ModelError("unknown ModelConfig fields %s" % extra)
        kw = dict(d)
        if "mlp_hidden" in kw:
            kw["mlp_hidden"] = tuple(int(h) for h in kw["mlp_hidden"])
        return cls(**kw).check()


def _normalise_scan(scan: torch.Tensor, laser_clip: float) -> torch.Tensor:
    """``(B, H)`` metres -> ``(B, H)`` in [0, 1]."""
    return torch.clamp(scan, 0.0, laser_clip) * (1.0 / laser_clip)


class Dropout(nn.Module):
    """Inverted dropout through :mod:`lics.learning.fused` (one fused pass on a CPU; ``F.dropout`` elsewhere)."""

    def __init__(self, p: float) -> None:
        super().__init__()
        self.p = float(p)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Any shape -> same shape."""
        return fused.dropout(x, self.p, self.training)

    def extra_repr(self) -> str:
        return "p=%g" % self.p


class _FeedForward(nn.Module):
    """Linear -> ReLU -> dropout -> Linear; ReLU and dropout fused (the widest activation of the model)."""

    def __init__(self, d_model: int, hidden: int, dropout: float) -> None:
        super().__init__()
        self.fc1 = nn.Linear(d_model, hidden)
        self.fc2 = nn.Linear(hidden, d_model)
        self.p = float(dropout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, n, d) -> (B, n, d)."""
        return self.fc2(fused.relu_dropout(self.fc1(x), self.p, self.training))


class _Attention(nn.Module):
    """Multi-head attention over fixed sequence lengths.

    Shapes are Python constants (batch is the only free dimension), so a traced graph (ONNX, TorchScript) has no
    shape arithmetic. Training uses the fused ``scaled_dot_product_attention``; tracing/export uses the same
    maths written as matmuls with a constant scale (fewer graph nodes).
    """

    def __init__(self, d_model: int, heads: int, dropout: float, n_query: int, n_memory: int, cross: bool) -> None:
        super().__init__()
        self.d_model = d_model
        self.heads = heads
        self.head_dim = d_model // heads
        self.n_query = n_query
        self.n_memory = n_memory
        self.cross = cross
        self.scale = 1.0 / math.sqrt(self.head_dim)
        if cross:
            self.q = nn.Linear(d_model, d_model)
            self.kv = nn.Linear(d_model, 2 * d_model)
        else:
            self.qkv = nn.Linear(d_model, 3 * d_model)
        self.out = nn.Linear(d_model, d_model)
        self.dropout = dropout

    def _split(self, x: torch.Tensor, n: int) -> torch.Tensor:
        return x.reshape(-1, n, self.heads, self.head_dim).transpose(1, 2)  # (B, n, d) -> (B, heads, n, hd)

    def forward(self, x: torch.Tensor, memory: torch.Tensor) -> torch.Tensor:
        """``x``: queries (B, n, d); ``memory``: keys/values (B, m, d) (ignored for self-attention); -> (B, n, d)."""
        if self.cross:
            q = self._split(self.q(x), self.n_query)
            k, v = torch.split(self.kv(memory), self.d_model, dim=-1)
            k, v = self._split(k, self.n_memory), self._split(v, self.n_memory)
        else:
            q, k, v = (self._split(t, self.n_query) for t in torch.split(self.qkv(x), self.d_model, dim=-1))
        if ATTENTION_KERNEL == "matmul" or (ATTENTION_KERNEL == "hybrid" and self.cross) or torch.jit.is_tracing() \
                or torch.jit.is_scripting():
            att = torch.softmax(torch.matmul(q * self.scale, k.transpose(-2, -1)), dim=-1)  # (B, heads, n, m)
            y = torch.matmul(att, v)
        else:
            y = F.scaled_dot_product_attention(q, k, v, dropout_p=self.dropout if self.training else 0.0)
        return self.out(y.transpose(1, 2).reshape(-1, self.n_query, self.d_model))  # (B, n, d)


class _Block(nn.Module):
    """Attention (self or cross) + feed-forward, each with a residual and a LayerNorm."""

    def __init__(self, cfg: ModelConfig, cross: bool) -> None:
        super().__init__()
        n_query = 1 if cross else cfg.patches
        self.attn = _Attention(cfg.d_model, cfg.heads, cfg.attn_dropout, n_query, cfg.patches, cross)
        self.norm1 = nn.LayerNorm(cfg.d_model)
        self.norm2 = nn.LayerNorm(cfg.d_model)
        self.ff = _FeedForward(cfg.d_model, cfg.ffn, cfg.dropout)
        self.drop = Dropout(cfg.dropout)
        self.norm_first = cfg.norm_first

    def forward(self, x: torch.Tensor, memory: torch.Tensor) -> torch.Tensor:
        """``x`` (B, n, d), ``memory`` (B, m, d) -> (B, n, d)."""
        if self.norm_first:
            x = x + self.drop(self.attn(self.norm1(x), memory))
            return x + self.drop(self.ff(self.norm2(x)))
        x = self.norm1(x + self.drop(self.attn(x, memory)))
        return self.norm2(x + self.drop(self.ff(x)))


class LicsTransformer(nn.Module):
    """The LiCS network: patch-embedded scan encoder, goal-query cross-attention decoder, linear head."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        cfg.check()
        self.cfg = cfg
        self.patches = cfg.patches
        self.patch_size = cfg.patch_size
        self.d_model = cfg.d_model
        self.laser_clip = float(cfg.laser_clip)
        self.embed = nn.Linear(cfg.patch_size, cfg.d_model)
        self.pos = nn.Parameter(torch.zeros(1, cfg.patches, cfg.d_model))
        nn.init.trunc_normal_(self.pos, std=0.02)
        self.encoder = nn.ModuleList([_Block(cfg, cross=False) for _ in range(cfg.enc_layers)])
        self.enc_norm = nn.LayerNorm(cfg.d_model) if cfg.norm_first else nn.Identity()
        self.goal_embed = nn.Linear(2, cfg.d_model)
        self.decoder = nn.ModuleList([_Block(cfg, cross=True) for _ in range(cfg.dec_layers)])
        self.dec_norm = nn.LayerNorm(cfg.d_model) if cfg.norm_first else nn.Identity()
        self.head = nn.Linear(cfg.d_model, 2)
        self.drop = Dropout(cfg.dropout)

    def forward(self, scan: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        """``scan`` (B, H) metres, ``goal`` (B, 2) unit vector -> (B, 2) normalised ``(v, ω)``."""
        x = _normalise_scan(scan, self.laser_clip).reshape(-1, self.patches, self.patch_size)  # (B, N, D)
        x = self.drop(self.embed(x) + self.pos)  # (B, N, d)
        for blk in self.encoder:
            x = blk(x, x)
        memory = self.enc_norm(x)  # (B, N, d)
        q = self.goal_embed(goal).unsqueeze(1)  # (B, 1, d)
        for blk in self.decoder:
            q = blk(q, memory)
        return self.head(self.dec_norm(q).reshape(-1, self.d_model))  # (B, 2)


class MlpPolicyNet(nn.Module):
    """Ablation: the flattened normalised scan concatenated with the goal through an MLP."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        cfg.check()
        self.cfg = cfg
        self.laser_clip = float(cfg.laser_clip)
        layers = []
        width = cfg.beams + 2
        for h in cfg.mlp_hidden:
            layers += [nn.Linear(width, int(h)), nn.GELU(), Dropout(cfg.dropout)]
            width = int(h)
        layers.append(nn.Linear(width, 2))
        self.net = nn.Sequential(*layers)

    def forward(self, scan: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        """``scan`` (B, H) metres, ``goal`` (B, 2) -> (B, 2)."""
        return self.net(torch.cat([_normalise_scan(scan, self.laser_clip), goal], dim=1))


class RecurrentPolicyNet(nn.Module):
    """Ablation: the scan fed to an RNN / LSTM as the sequence of its N patches; the last hidden state and the
    embedded goal go through a small head."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        cfg.check()
        self.cfg = cfg
        self.laser_clip = float(cfg.laser_clip)
        self.patches = cfg.patches
        self.patch_size = cfg.patch_size
        rnn_cls = nn.LSTM if cfg.arch == "lstm" else nn.RNN
        drop = cfg.dropout if cfg.rnn_layers > 1 else 0.0
        self.rnn = rnn_cls(cfg.patch_size, cfg.rnn_hidden, cfg.rnn_layers, batch_first=True, dropout=drop)
        self.goal_embed = nn.Linear(2, cfg.rnn_hidden)
        self.head = nn.Sequential(
            nn.Linear(2 * cfg.rnn_hidden, cfg.rnn_hidden), nn.GELU(), Dropout(cfg.dropout),
            nn.Linear(cfg.rnn_hidden, 2),
        )

    def forward(self, scan: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        """``scan`` (B, H) metres, ``goal`` (B, 2) -> (B, 2)."""
        x = _normalise_scan(scan, self.laser_clip).reshape(-1, self.patches, self.patch_size)  # (B, N, D)
        seq, _ = self.rnn(x)  # (B, N, hidden)
        h = torch.cat([seq[:, -1], self.goal_embed(goal)], dim=1)  # (B, 2 hidden)
        return self.head(h)


def build_model(cfg: ModelConfig) -> nn.Module:
    """The network for ``cfg.arch`` (randomly initialised)."""
    cfg.check()
    if cfg.arch == "transformer":
        return LicsTransformer(cfg)
    if cfg.arch == "mlp":
        return MlpPolicyNet(cfg)
    return RecurrentPolicyNet(cfg)


def count_parameters(model: nn.Module) -> int:
    """Number of trainable parameters."""
    return int(sum(p.numel() for p in model.parameters() if p.requires_grad))
