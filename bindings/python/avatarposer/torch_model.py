# The AvatarPoser network in PyTorch, loaded from and saved to our .safetensors weights
# (docs/weights-format.md), for fine-tuning the shipped model and for the ONNX export
# (onnx_export.py). Layer for layer the trainer's libtorch model (src/offline/train/model.cc) and
# the runtime's engine (src/runtime/network.cc): tests/onnx/test_torch_model.py holds it to the
# engine's outputs within 1e-4.
"""AvatarPoser in PyTorch: ``AvatarPoser.load(path)``, ``model.save(path)``.

Input ``x`` [batch, frames, input_dim] tracker features (avatarposer-facts.md layout); output
per frame: 6D pelvis orientation, 21 x 6D local rotations (132 values), then, for a model that
predicts it, the pelvis position minus the head position (3 more), then, for a model with foot
contacts, the left and right feet's contact logits (2 more).
"""

import json
import math
import struct

import numpy as np
import torch
from torch import nn

_DTYPES = {"F32": np.float32, "F16": np.float16}  # what the trainer's export writes
_LN_EPS = 1e-5  # nn.LayerNorm's, as the trainer's and the runtime's


class WeightsError(ValueError):
    """A weights file that cannot be read as an AvatarPoser network (the message names it)."""


def read_safetensors(path):
    """Returns ({name: float32 ndarray}, {metadata key: str}) of a .safetensors file."""
    try:
        with open(path, "rb") as f:
            data = f.read()
    except OSError as e:
        raise WeightsError(f"{path}: cannot read: {e.strerror}") from None
    if len(data) < 8:
        raise WeightsError(f"{path}: not a safetensors file (shorter than its header length)")
    (n,) = struct.unpack("<Q", data[:8])
    if n > len(data) - 8:
        raise WeightsError(f"{path}: header of {n} bytes announced, the file is {len(data)} bytes")
    try:
        header = json.loads(data[8 : 8 + n])
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise WeightsError(f"{path}: the header is not JSON ({e})") from None
    if not isinstance(header, dict):
        raise WeightsError(f"{path}: the header is not a JSON object")
    metadata = header.pop("__metadata__", {})
    body = memoryview(data)[8 + n :]
    tensors = {}
    for name, info in header.items():
        try:
            dtype = _DTYPES[info["dtype"]]
            begin, end = info["data_offsets"]
            shape = [int(d) for d in info["shape"]]
        except (KeyError, TypeError, ValueError):
            raise WeightsError(f"{path}: tensor '{name}': dtype must be F32 or F16, with shape "
                               "and data_offsets") from None
        size = np.dtype(dtype).itemsize * math.prod(shape)
        if not 0 <= begin <= end <= len(body) or end - begin != size:
            raise WeightsError(f"{path}: tensor '{name}': data_offsets [{begin}, {end}] do not "
                               f"fit {info['dtype']} x {shape} in the data section")
        tensors[name] = np.frombuffer(body[begin:end], dtype).reshape(shape).astype(np.float32)
    return tensors, metadata


def write_safetensors(path, tensors, metadata):
    """Writes {name: float32 ndarray} and {key: str} metadata (F32, names in order)."""
    header, offset, blobs = {}, 0, []
    for name in sorted(tensors):
        b = np.ascontiguousarray(tensors[name], dtype="<f4").tobytes()
        header[name] = {"dtype": "F32", "shape": list(tensors[name].shape),
                        "data_offsets": [offset, offset + len(b)]}
        blobs.append(b)
        offset += len(b)
    header["__metadata__"] = metadata
    text = json.dumps(header, separators=(",", ":")).encode()
    text += b" " * (-(8 + len(text)) % 8)  # the data section starts 8-aligned
    with open(path, "wb") as f:
        f.write(struct.pack("<Q", len(text)) + text + b"".join(blobs))


class Mlp(nn.Sequential):
    """Linear, ReLU, Linear: the Stabilizer and the decoders (parameters "0.*" and "2.*")."""

    def __init__(self, inp, hidden, out):
        super().__init__(nn.Linear(inp, hidden), nn.ReLU(), nn.Linear(hidden, out))


class SelfAttention(nn.Module):
    """Multi-head self-attention with nn.MultiheadAttention's parameter names."""

    def __init__(self, d_model, heads, dropout):
        super().__init__()
        self.heads = heads
        self.scale = 1 / math.sqrt(d_model // heads)
        self.in_proj_weight = nn.Parameter(torch.empty(3 * d_model, d_model))
        self.in_proj_bias = nn.Parameter(torch.zeros(3 * d_model))
        self.out_proj = nn.Linear(d_model, d_model)
        self.dropout = nn.Dropout(dropout)
        nn.init.xavier_uniform_(self.in_proj_weight)

    def split_heads(self, x):  # [B, T, D] -> [B, H, T, D / H]
        b, t, d = x.shape
        return x.reshape(b, t, self.heads, d // self.heads).transpose(1, 2)

    def project(self, x, block):  # block 0, 1, 2: queries, keys, values of x [B, T, D]
        d = x.shape[-1]
        w = self.in_proj_weight[block * d : (block + 1) * d]
        return nn.functional.linear(x, w, self.in_proj_bias[block * d : (block + 1) * d])

    def attend(self, q, k, v, mask):
        """softmax(q k^T / sqrt(d_head) + mask) v per head: q [B, Tq, D], k, v [B, Tk, D],
        mask broadcast to [B, H, Tq, Tk] (0 visible, -1e30 hidden) -> [B, Tq, D]."""
        q, k, v = self.split_heads(q), self.split_heads(k), self.split_heads(v)
        scores = q @ k.transpose(-1, -2) * self.scale + mask
        o = self.dropout(torch.softmax(scores, -1)) @ v
        return self.out_proj(o.transpose(1, 2).flatten(2))


class EncoderLayer(nn.Module):
    """nn.TransformerEncoderLayer (post-norm, ReLU) written out, with its parameter names."""

    def __init__(self, d_model, heads, ff, dropout):
        super().__init__()
        self.self_attn = SelfAttention(d_model, heads, dropout)
        self.linear1 = nn.Linear(d_model, ff)
        self.linear2 = nn.Linear(ff, d_model)
        self.norm1 = nn.LayerNorm(d_model, eps=_LN_EPS)
        self.norm2 = nn.LayerNorm(d_model, eps=_LN_EPS)
        self.dropout = nn.Dropout(dropout)

    def feed_forward(self, x, attn):  # the residual blocks after the attention
        h = self.norm1(x + self.dropout(attn))
        f = self.linear2(self.dropout(torch.relu(self.linear1(h))))
        return self.norm2(h + self.dropout(f))

    def forward(self, x, mask, queries):
        """x [B, T, D]; only the last `queries` frames query (their outputs [B, queries, D])."""
        xq = x[:, -queries:]
        a = self.self_attn
        attn = a.attend(a.project(xq, 0), a.project(x, 1), a.project(x, 2), mask)
        return self.feed_forward(xq, attn)

    def step(self, x, past_k, past_v, mask):
        """One new frame x [B, 1, D] attending to cached keys/values [B, P, D] and itself."""
        a = self.self_attn
        k = torch.cat([past_k, a.project(x, 1)], 1)
        v = torch.cat([past_v, a.project(x, 2)], 1)
        return self.feed_forward(x, a.attend(a.project(x, 0), k, v, mask)), k, v


class Encoder(nn.Module):
    def __init__(self, arch, dropout):
        super().__init__()
        self.layers = nn.ModuleList(
            EncoderLayer(arch["d_model"], arch["heads"], arch["ff"], dropout)
            for _ in range(arch["layers"]))


class AvatarPoser(nn.Module):
    """The "paper" (full attention, output at the last frame) and "streaming" (causal, an output
    at every frame) variants; `arch` is the weights' config "model" object (model_arch.h)."""

    def __init__(self, arch, dropout=0.0):
        super().__init__()
        if arch.get("variant") not in ("paper", "streaming"):
            raise WeightsError(f"variant {arch.get('variant')!r}: the PyTorch model is the "
                               "Transformer's (\"paper\" or \"streaming\"), not the baselines'")
        if not arch.get("stabilizer", True):
            raise WeightsError("the no-Stabilizer ablation is not in the PyTorch model")
        if arch["d_model"] % arch["heads"]:
            raise WeightsError(f"d_model {arch['d_model']} is not a multiple of heads "
                               f"{arch['heads']}")
        self.arch = dict(arch)
        self.causal = arch["variant"] == "streaming"
        d = arch["d_model"]
        self.linear_embedding = nn.Linear(arch["input_dim"], d)
        self.transformer_encoder = Encoder(arch, dropout)
        self.stabilizer = Mlp(d, arch["stabilizer_hidden"], 6)
        self.joint_rotation_decoder = Mlp(d, arch["decoder_hidden"], 126)
        if arch.get("predict_translation", False):
            self.translation_decoder = Mlp(d, arch["stabilizer_hidden"], 3)
        if arch.get("foot_contacts", False):
            self.foot_contact_decoder = Mlp(d, arch["stabilizer_hidden"], 2)
        self.metadata = {}

    @property
    def output_dim(self):
        return (132 + 3 * hasattr(self, "translation_decoder") +
                2 * hasattr(self, "foot_contact_decoder"))

    def heads(self, h):
        out = [self.stabilizer(h), self.joint_rotation_decoder(h)]
        if hasattr(self, "translation_decoder"):
            out.append(self.translation_decoder(h))
        if hasattr(self, "foot_contact_decoder"):
            out.append(self.foot_contact_decoder(h))
        return torch.cat(out, -1)

    def attention_mask(self, t, queries):
        """[queries, t]: the last `queries` of t frames; causal: frame i sees frames <= i."""
        if not self.causal:
            return torch.zeros(queries, t)
        i = torch.arange(t - queries, t).unsqueeze(1)
        return (torch.arange(t).unsqueeze(0) > i).float() * -1e30

    def forward(self, x, last_only=None):
        """x [B, T, input_dim] -> [B, T, out] (streaming) or the last frame's [B, out] (paper,
        or last_only=True: the last layer then computes the last frame only)."""
        last_only = not self.causal if last_only is None else last_only
        h = self.linear_embedding(x)
        t = x.shape[1]
        layers = self.transformer_encoder.layers
        for i, layer in enumerate(layers):
            queries = 1 if last_only and i + 1 == len(layers) else t
            h = layer(h, self.attention_mask(t, queries), queries)
        return self.heads(h[:, -1] if last_only else h)

    def step(self, x, past_keys, past_values, past_frames):
        """One frame of the layer-cache stream (the runtime's StreamMode::kLayerCache, causal
        variant only): x [B, input_dim]; past_keys, past_values [B, layers, window - 1, d_model],
        each layer's keys and values of the previous frames, oldest first, of which the last
        past_frames [B] (int, 0..window - 1) are real. Returns the frame's outputs [B, out], the
        caches shifted by this frame and min(past_frames + 1, window - 1)."""
        p = past_keys.shape[2]
        # Cache slot j is visible when j >= P - past_frames; the new frame (slot P) always is.
        hidden = torch.arange(p).unsqueeze(0) < (p - past_frames).unsqueeze(1)  # [B, P]
        itself = torch.zeros_like(hidden[:, :1], dtype=torch.float)
        mask = torch.cat([hidden.float() * -1e30, itself], 1)
        mask = mask[:, None, None, :]  # [B, 1, 1, P + 1] over heads and the one query
        h = self.linear_embedding(x).unsqueeze(1)
        keys, values = [], []
        for i, layer in enumerate(self.transformer_encoder.layers):
            h, k, v = layer.step(h, past_keys[:, i], past_values[:, i], mask)
            keys.append(k[:, 1:])
            values.append(v[:, 1:])
        frames = torch.clamp(past_frames + 1, max=p)
        return self.heads(h[:, 0]), torch.stack(keys, 1), torch.stack(values, 1), frames

    def probe_outputs(self):
        """The self-check's outputs (docs/weights-format.md): the last frame's on the probe
        window, frame f feature k = 0.5 sin(0.7 k + 1.3 f)."""
        w, f = self.arch["window"], self.arch["input_dim"]
        k, frame = torch.arange(f).double(), torch.arange(w).double()[:, None]
        probe = 0.5 * torch.sin(0.7 * k + 1.3 * frame)
        training = self.training
        with torch.no_grad():
            out = self.eval().forward(probe.float()[None], last_only=True)[0]
        self.train(training)
        return out

    @classmethod
    def load(cls, path, dropout=None):
        """The network of a weights file (dropout: the config's training dropout by default)."""
        tensors, metadata = read_safetensors(path)
        try:
            config = json.loads(metadata["config"])
            arch = config["model"]
        except (KeyError, TypeError, json.JSONDecodeError):
            raise WeightsError(f"{path}: no training config (metadata 'config' with a 'model' "
                               "object): not an avatarposer export") from None
        try:
            model = cls(arch, arch.get("dropout", 0.0) if dropout is None else dropout)
        except (KeyError, WeightsError) as e:
            raise WeightsError(f"{path}: config model: {e}") from None
        own = model.state_dict()
        missing, unexpected = sorted(set(own) - set(tensors)), sorted(set(tensors) - set(own))
        if missing or unexpected:
            raise WeightsError(f"{path}: tensors missing {missing[:3]}, "
                               f"unexpected {unexpected[:3]}")
        for name, value in tensors.items():
            if tuple(own[name].shape) != value.shape:
                raise WeightsError(f"{path}: tensor '{name}' has shape {list(value.shape)}, the "
                                   f"config needs {list(own[name].shape)}")
        model.load_state_dict({k: torch.from_numpy(v.copy()) for k, v in tensors.items()})
        model.metadata = dict(metadata)
        model.check_probe(path)
        return model.eval()

    def check_probe(self, origin):
        """The runtime's self-check (network.cc): the stored outputs on the probe window within
        1e-3 (relative above 1) of this model's; a file without one passes."""
        stored = self.metadata.get("self_check", "").split()
        if not stored:
            return
        if stored[0] != "v1" or len(stored) != self.output_dim + 1:
            raise WeightsError(f"{origin}: metadata 'self_check' is not v1 and "
                               f"{self.output_dim} numbers")
        want = torch.tensor([float(v) for v in stored[1:]])
        worst = (self.probe_outputs() - want).abs().max().item()
        if not worst <= 1e-3 * max(1.0, want.abs().max().item()):
            raise WeightsError(f"{origin}: the self-check fails (outputs differ by {worst:.3g} "
                               "on the probe window): this is not the network the file was "
                               "exported as (config, dtype or tensors changed)")

    def save(self, path, iteration=None):
        """Writes the weights (F32) with the loaded file's metadata and a fresh self-check, so
        the runtime (and `avatarposer run`) loads them; `iteration` updates the metadata's."""
        if "config" not in self.metadata:
            raise WeightsError("save: this model was not loaded from a weights file (no metadata "
                               "to keep); train with `avatarposer train` for a new one")
        meta = dict(self.metadata)
        if iteration is not None:
            meta["iteration"] = str(iteration)
        meta["self_check"] = "v1" + "".join(f" {x:.9g}" for x in self.probe_outputs().tolist())
        tensors = {k: v.detach().cpu().float().numpy() for k, v in self.state_dict().items()}
        write_safetensors(path, tensors, meta)


class FullWindow(nn.Module):
    """The last frame's outputs of a window [B, T, input_dim] -> [B, out] (the ONNX full-window
    graph, the runtime's PoseNetwork::Forward)."""

    def __init__(self, model):
        super().__init__()
        self.model = model

    def forward(self, window):
        return self.model(window, last_only=True)


class StreamStep(nn.Module):
    """AvatarPoser.step as a module (the ONNX streaming graph, PoseNetwork::Stream's layer
    cache)."""

    def __init__(self, model):
        super().__init__()
        self.model = model

    def forward(self, features, past_keys, past_values, past_frames):
        return self.model.step(features, past_keys, past_values, past_frames)
