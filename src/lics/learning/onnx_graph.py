"""The batch-1 LiCS Transformer written directly as an ONNX graph, with onnxruntime's contrib operators.

:class:`lics.learning.export.Batch1Transformer` lets torch's exporter trace the network; the graph here is
built node by node from the same weights instead, for one sample on a CPU where onnxruntime's per-operator
costs add up (measured with onnxruntime 1.19.2 and 1.32 on one thread):

- each encoder self-attention is one ``com.microsoft.Attention`` node (the q/k/v projection, the 4 heads, the
  softmax and the weighted sum in one kernel) instead of a Gemm, a Reshape / Transpose / Split chain, two
  matrix products, a softmax and the way back (about 13 µs less per layer);
- in the decoder (one token) each residual sum and the LayerNorm after it are one
  ``com.microsoft.SkipLayerNormalization`` (which also adds the bias of the projection before it and passes the
  sum on to the next residual); in the encoder (36 tokens) they stay an Add and a LayerNormalization, because
  onnxruntime 1.32's SkipLayerNormalization costs about 0.2 µs a token (1.19.2's is faster than the two nodes,
  1.32's slower: the split is the one that is faster under both);
- the decoder's single query attends with plain matrix products (``com.microsoft.MultiHeadAttention`` is
  slower for one query), and without projecting the encoder memory to keys and values: per head the query
  becomes ``q_h Wk_h`` (the query projection folded in: one Gemm for all heads) and is matched against the
  memory itself (the key bias adds the same to every score and cancels in the softmax); the weighted memory
  goes through ``Wv_h`` folded into the output projection (the weights sum to 1, so the value bias becomes a
  constant). That is 221k multiply-adds and four nodes fewer than projecting 36 keys and values per layer;
- the stream is 2-D ``(tokens, d_model)``, so every linear layer is one Gemm (onnxruntime fuses the FFN's
  ReLU into it) and the only reshapes are the ones around the attention nodes.

Folded constants (the 1 / laser_clip of the input into the patch embedding, the positional embedding into its
bias, the attention scale and the projections of the decoder's attention as above) change results only by
float rounding; the export checks the graph against eager torch on the manifest's probes
(:func:`lics.learning.export.export_runtime`).

Only the pre-norm Transformer has this form (:func:`supports`); other networks are exported by tracing.
"""

from __future__ import annotations

import math
from typing import Dict, List, Optional, Tuple

import numpy as np
from torch import nn

__all__ = ["CONTRIB_DOMAIN", "build", "decoder_arrays", "supports"]

CONTRIB_DOMAIN = "com.microsoft"
OPSET = 17


def supports(model: nn.Module) -> bool:
    """Whether ``model`` is a network this builder writes (a pre-norm :class:`LicsTransformer`)."""
    cfg = getattr(model, "cfg", None)
    return (cfg is not None and cfg.arch == "transformer" and bool(cfg.norm_first) and cfg.enc_layers >= 1
            and hasattr(model, "encoder") and hasattr(model, "decoder"))


class _Graph:
    """Nodes and float32 initializers of the graph being written."""

    def __init__(self) -> None:
        from onnx import helper, numpy_helper

        self.helper, self.numpy_helper = helper, numpy_helper
        self.nodes: List[object] = []
        self.inits: List[object] = []
        self._names: Dict[str, int] = {}

    def const(self, name: str, value: object, dtype: object = np.float32) -> str:
        arr = np.ascontiguousarray(np.asarray(value, dtype=dtype))
        self.inits.append(self.numpy_helper.from_array(arr, name))
        return name

    def weight(self, name: str, tensor: object) -> str:
        return self.const(name, tensor.detach().cpu().double().numpy())

    def node(self, op: str, inputs: List[str], outputs: List[str], domain: str = "", **attrs: object) -> str:
        k = self._names.get(op, 0)
        self._names[op] = k + 1
        self.nodes.append(self.helper.make_node(op, inputs, outputs, name="%s_%d" % (op, k), domain=domain, **attrs))
        return outputs[0]

    def linear(self, x: str, layer: nn.Linear, name: str, bias: bool = True, out: Optional[str] = None) -> str:
        """``x (m, in) @ W.T (+ b)``: one Gemm (output ``out``, default ``name``)."""
        ins = [x, self.weight(name + ".w", layer.weight)]
        if bias:
            ins.append(self.weight(name + ".b", layer.bias))
        return self.node("Gemm", ins, [out or name], transB=1)

    def layer_norm(self, x: str, norm: nn.LayerNorm, name: str) -> str:
        return self.node("LayerNormalization", [x, self.weight(name + ".g", norm.weight),
                                                self.weight(name + ".beta", norm.bias)],
                         [name], axis=-1, epsilon=float(norm.eps))

    def residual_block(self, att: str, x: str, blk: nn.Module, nxt: Optional[nn.LayerNorm], pre: str, out: str,
                       last: bool, fused: bool, proj: Optional[Tuple[np.ndarray, np.ndarray]] = None) -> List[str]:
        """The rest of a pre-norm block after its attention heads ``att`` (concatenated, before the output
        projection) on the residual stream ``x``: ``x1 = x + out(att)``, ``x2 = x1 + FFN(norm2(x1))``; returns
        ``[nxt(x2), x2]`` (``[nxt(x2)]`` for the ``last`` block, whose sum nothing reads; ``[x2]`` when ``nxt`` is
        ``None``: an Add).

        ``fused``: each residual sum and the LayerNorm after it are one SkipLayerNormalization (which adds the
        bias too); else an Add and a LayerNormalization (onnxruntime 1.32's SkipLayerNormalization costs about
        0.2 µs a token, more than the two nodes on the encoder's 36; 1.19's less).

        ``proj``: the output projection as ``(weight (out, in), bias)`` arrays (default: the block's own)."""
        w, b = proj if proj is not None else (blk.attn.out.weight.detach().cpu().double().numpy(),
                                              blk.attn.out.bias.detach().cpu().double().numpy())
        out_w, out_b = self.const(pre + "out.w", w), self.const(pre + "out.b", b)
        a = self.node("Gemm", [att, out_w] + ([] if fused else [out_b]), [pre + "out"], transB=1)
        if fused:
            h2, _, _, x1 = self.skip_norm(a, x, out_b, blk.norm2, pre + "norm2")
        else:
            x1 = self.node("Add", [x, a], [pre + "sum1"])
            h2 = self.layer_norm(x1, blk.norm2, pre + "norm2")
        f = self.node("Relu", [self.linear(h2, blk.ff.fc1, pre + "fc1")], [pre + "fc1.relu"])
        f = self.linear(f, blk.ff.fc2, pre + "fc2", bias=not fused or nxt is None)
        if fused and nxt is not None:
            outs = self.skip_norm(f, x1, self.weight(pre + "fc2.b", blk.ff.fc2.bias), nxt, out, keep_sum=not last)
            return [outs[0], outs[-1]] if not last else [outs[0]]
        if nxt is None:  # the stream itself is the output (the split form's encoder)
            return [self.node("Add", [x1, f], [out])]
        x2 = self.node("Add", [x1, f], [pre + "sum2"])
        return [self.layer_norm(x2, nxt, out)] + ([] if last else [x2])

    def skip_norm(self, x: str, skip: str, bias: Optional[str], norm: nn.LayerNorm, name: str,
                  keep_sum: bool = True) -> List[str]:
        """``norm(x + skip + bias)`` and (``keep_sum``) the sum itself: one SkipLayerNormalization."""
        ins = [x, skip, self.weight(name + ".g", norm.weight), self.weight(name + ".beta", norm.bias)]
        if bias is not None:
            ins.append(bias)
        outs = [name] + (["", "", name + ".sum"] if keep_sum else [])
        self.node("SkipLayerNormalization", ins, outs, domain=CONTRIB_DOMAIN, epsilon=float(norm.eps))
        return outs


def _array(t: object) -> np.ndarray:
    return t.detach().cpu().double().numpy()


def _fold_decoder(model: nn.Module) -> Dict[str, np.ndarray]:
    """The complete graph's decoder attention, folded (float64): per layer ``dec{i}.qk.w`` (heads d, d) /
    ``.b`` and ``dec{i}.proj.w`` (d, heads d) / ``.b``.

    The decoder's one query attends to the memory without projecting the memory to keys and values: per head,
    ``q_h . (Wk_h m + bk_h) = (q_h Wk_h) . m + q_h . bk_h``, and the last term (the same for every key) drops out
    of the softmax; ``sum_j a_j (Wv_h m_j + bv_h) = Wv_h (sum_j a_j m_j) + bv_h``, and ``Wv`` folds into the
    output projection. The query projection (and the attention scale) folds into ``q_h Wk_h`` (one Gemm to
    ``(heads, d)``).
    """
    cfg = model.cfg
    d = cfg.d_model
    hd = d // cfg.heads
    scale = 1.0 / math.sqrt(hd)
    heads = range(0, d, hd)
    out = {}
    for i, blk in enumerate(model.decoder):
        pre = "dec%d." % i
        wq, bq = _array(blk.attn.q.weight) * scale, _array(blk.attn.q.bias) * scale  # rows: the query's features
        wkv, bkv = _array(blk.attn.kv.weight), _array(blk.attn.kv.bias)
        wk, wv, bv = wkv[:d], wkv[d:], bkv[d:]
        wo, bo = _array(blk.attn.out.weight), _array(blk.attn.out.bias)
        out[pre + "qk.w"] = np.concatenate([wk[o:o + hd].T @ wq[o:o + hd] for o in heads], 0)  # (h d, d_in)
        out[pre + "qk.b"] = np.concatenate([bq[o:o + hd] @ wk[o:o + hd] for o in heads])
        out[pre + "proj.w"] = np.concatenate([wo[:, o:o + hd] @ wv[o:o + hd] for o in heads], 1)  # (d, h d)
        out[pre + "proj.b"] = bo + wo @ bv
    return out


def decoder_arrays(model: nn.Module) -> Tuple[Dict[str, np.ndarray], float]:
    """The split form's decoder (:mod:`lics.inference.decoder`): the final encoder LayerNorm, the goal embedding,
    the decoder layers, the final LayerNorm and the head, each as its module's weight and bias (float64, keyed as
    :func:`lics.inference.decoder.decoder_keys` names them), and the LayerNorms' one epsilon.

    Raises:
        ValueError: a network :func:`supports` says no to, or LayerNorms with different epsilons.
    """
    if not supports(model):
        raise ValueError("the split form is written for a pre-norm LiCS Transformer only")
    mods = {"enc_norm": model.enc_norm, "goal_embed": model.goal_embed, "dec_norm": model.dec_norm,
            "head": model.head}
    for i, blk in enumerate(model.decoder):
        pre = "dec%d." % i
        mods.update({pre + "norm1": blk.norm1, pre + "q": blk.attn.q, pre + "kv": blk.attn.kv,
                     pre + "out": blk.attn.out, pre + "norm2": blk.norm2, pre + "fc1": blk.ff.fc1,
                     pre + "fc2": blk.ff.fc2})
    out = {}
    for name, m in mods.items():
        norm = isinstance(m, nn.LayerNorm)
        out[name + (".g" if norm else ".w")] = _array(m.weight)
        out[name + ".b"] = _array(m.bias)
    eps = {float(m.eps) for m in mods.values() if isinstance(m, nn.LayerNorm)}
    if len(eps) != 1:
        raise ValueError("the decoder's LayerNorms have different epsilons %s" % sorted(eps))
    return out, eps.pop()


def build(model: nn.Module, encoder_only: bool = False) -> bytes:
    """The serialised batch-1 ONNX graph of a pre-norm LiCS Transformer: inputs ``scan`` (1, H), ``goal``
    (1, 2); output ``action`` (1, 2).

    ``encoder_only``: the split form's encoder (:mod:`lics.inference.decoder`): input ``scan`` only, output
    ``encoded`` (N, d), the residual stream after the last encoder block (before ``enc_norm``).

    Raises:
        ValueError: a network :func:`supports` says no to.
    """
    from onnx import TensorProto, helper

    if not supports(model):
        raise ValueError("the contrib-operator graph is written for a pre-norm LiCS Transformer only")
    model = model.eval()
    cfg = model.cfg
    n, p, d, h = cfg.patches, cfg.patch_size, cfg.d_model, cfg.heads
    clip = float(cfg.laser_clip)
    g = _Graph()
    i64 = np.int64

    # patch embedding: clip, (N, D) patches, one Gemm (1 / clip folded into the weights, pos into the bias)
    x = g.node("Clip", ["scan", g.const("zero", 0.0), g.const("laser_clip", clip)], ["clipped"])
    x = g.node("Reshape", [x, g.const("patch_shape", [n, p], i64)], ["patches"])
    w = model.embed.weight.detach().double().numpy() * (1.0 / clip)
    b = (model.embed.bias + model.pos[0]).detach().double().numpy()  # (N, d): the bias broadcasts per patch
    x = g.node("Gemm", [x, g.const("embed.w", w), g.const("embed.b", b)], ["embedded"], transB=1)

    tokens3 = g.const("tokens3", [1, n, d], i64)
    tokens2 = g.const("tokens2", [n, d], i64)
    blocks = list(model.encoder)
    hx = g.layer_norm(x, blocks[0].norm1, "enc0.h")
    for i, blk in enumerate(blocks):
        pre = "enc%d." % i
        # self-attention: one Attention node on (1, N, d); its packed [q | k | v] weight is the qkv layer's
        a = g.node("Reshape", [hx, tokens3], [pre + "h3"])
        a = g.node("Attention", [a, g.const(pre + "qkv.w", blk.attn.qkv.weight.detach().double().numpy().T),
                                 g.weight(pre + "qkv.b", blk.attn.qkv.bias)], [pre + "att3"],
                   domain=CONTRIB_DOMAIN, num_heads=h)
        a = g.node("Reshape", [a, tokens2], [pre + "att"])
        last = i + 1 == len(blocks)
        if last and encoder_only:
            g.residual_block(a, x, blk, None, pre, "encoded", last, fused=False)
            break
        outs = g.residual_block(a, x, blk, model.enc_norm if last else blocks[i + 1].norm1, pre,
                                "memory" if last else "enc%d.h" % (i + 1), last, fused=False)
        hx, x = outs[0], outs[-1]
    if encoder_only:
        inputs = [helper.make_tensor_value_info("scan", TensorProto.FLOAT, [1, cfg.beams])]
        outputs = [helper.make_tensor_value_info("encoded", TensorProto.FLOAT, [n, d])]
        return _serialise(g, helper, "lics_batch1_encoder", inputs, outputs)
    memory = hx  # (N, d) = enc_norm(x)

    # the decoder, folded as _fold_decoder says: per head, (q_h Wk_h) against the memory, Wv_h in the projection
    folded = _fold_decoder(model)
    dec = list(model.decoder)
    q = g.linear("goal", model.goal_embed, "goal_embed")  # (1, d)
    hq = g.layer_norm(q, dec[0].norm1, "dec0.h")
    per_head = g.const("query_heads", [h, d], i64)
    flat = g.const("context_flat", [1, h * d], i64)
    for i, blk in enumerate(dec):
        pre = "dec%d." % i
        qk_w, qk_b = g.const(pre + "qk.w", folded[pre + "qk.w"]), g.const(pre + "qk.b", folded[pre + "qk.b"])
        qk = g.node("Gemm", [hq, qk_w, qk_b], [pre + "qk"], transB=1)
        qk = g.node("Reshape", [qk, per_head], [pre + "qk.heads"])  # (h, d)
        sc = g.node("Gemm", [qk, memory], [pre + "scores"], transB=1)  # (h, N)
        sc = g.node("Softmax", [sc], [pre + "att.p"], axis=-1)
        ctx = g.node("MatMul", [sc, memory], [pre + "context"])  # (h, d): per head, the weighted memory
        ctx = g.node("Reshape", [ctx, flat], [pre + "context.flat"])
        last = i + 1 == len(dec)
        outs = g.residual_block(ctx, q, blk, model.dec_norm if last else dec[i + 1].norm1, pre,
                                "dec.out" if last else "dec%d.h" % (i + 1), last, fused=True,
                                proj=(folded[pre + "proj.w"], folded[pre + "proj.b"]))
        hq, q = outs[0], outs[-1]
    g.linear(hq, model.head, "head", out="action")
    inputs = [helper.make_tensor_value_info("scan", TensorProto.FLOAT, [1, cfg.beams]),
              helper.make_tensor_value_info("goal", TensorProto.FLOAT, [1, 2])]
    outputs = [helper.make_tensor_value_info("action", TensorProto.FLOAT, [1, 2])]
    return _serialise(g, helper, "lics_batch1_contrib", inputs, outputs)


def _serialise(g: _Graph, helper: object, name: str, inputs: List[object], outputs: List[object]) -> bytes:
    graph = helper.make_graph(g.nodes, name, inputs, outputs, initializer=g.inits)
    proto = helper.make_model(graph, producer_name="lics", opset_imports=[
        helper.make_opsetid("", OPSET), helper.make_opsetid(CONTRIB_DOMAIN, 1)])
    proto.ir_version = 8  # what onnxruntime 1.19.2 (the run-time floor) reads
    return proto.SerializeToString()
