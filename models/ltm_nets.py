"""The two networks of LangToMo at the sizes this project trains, shared by the probe
exporter and the training scripts.

System 2: diffusers' UNet2DConditionModel (what the official LangToMo code uses), scaled down
from block channels 128..512 / 118M params to three levels of 32/64/96 channels (2.70M params) so that it
trains on two CPU cores; attention (self + cross to the sentence) only at 16x16 and in the
middle block, where 256 tokens keep it cheap (at 32x32 it cost 3/4 of the runtime). Inputs follow `ltm_contract`: sample [1,7,H,W], timestep [1],
text [1,1,384] -> out [1,2,H,W].

System 1: a ViT-Tiny-style encoder (patch 8, width 192, 6 layers, 3 heads) over
[flow(2), x_i(3), x_{i+j}(3)] -> tanh action [dx, dy, dz, grip].
"""
import torch
from torch import nn

import ltm_contract as C


def make_unet(sample_size: int = C.PROFILE_64):
    from diffusers import UNet2DConditionModel

    return UNet2DConditionModel(
        sample_size=sample_size,
        in_channels=C.UNET_IN_CHANNELS,
        out_channels=C.UNET_OUT_CHANNELS,
        block_out_channels=(32, 64, 96),
        layers_per_block=1,
        down_block_types=("DownBlock2D", "DownBlock2D", "CrossAttnDownBlock2D"),
        up_block_types=("CrossAttnUpBlock2D", "UpBlock2D", "UpBlock2D"),
        cross_attention_dim=C.TEXT_EMBED_DIM,
        attention_head_dim=8,
        norm_num_groups=8,
    )


class UnetContract(nn.Module):
    """Wraps the diffusers U-Net in the contract's signature (tensor in, tensor out)."""

    def __init__(self, unet):
        super().__init__()
        self.unet = unet

    def forward(self, sample, timestep, text):
        return self.unet(sample, timestep, encoder_hidden_states=text, return_dict=False)[0]


class Block(nn.Module):
    def __init__(self, dim, heads, mlp_ratio=4):
        super().__init__()
        self.heads = heads
        self.n1 = nn.LayerNorm(dim)
        self.qkv = nn.Linear(dim, 3 * dim)
        self.proj = nn.Linear(dim, dim)
        self.n2 = nn.LayerNorm(dim)
        self.mlp = nn.Sequential(nn.Linear(dim, mlp_ratio * dim), nn.GELU(), nn.Linear(mlp_ratio * dim, dim))

    def forward(self, x):
        b, n, d = x.shape
        h = self.heads
        q, k, v = self.qkv(self.n1(x)).reshape(b, n, 3, h, d // h).permute(2, 0, 3, 1, 4)
        att = torch.softmax(q @ k.transpose(-2, -1) * (d // h) ** -0.5, dim=-1)
        x = x + self.proj((att @ v).transpose(1, 2).reshape(b, n, d))
        return x + self.mlp(self.n2(x))


class VitT(nn.Module):
    """LTM-S's System 1 (paper §3): [y(i,i+k), x_i, x_(i+j)] -> [dx, dy, dz, grip] in [-1, 1].

    `grip_logit`: the grip output is tanh(z / 2) = 2 sigmoid(z) - 1 of a logit z trained as a
    class (open / closed, `train_vit.py`); `raw` gives the pre-activation [dx, dy, dz, z].

    `stem`: "patch" embeds each patch by one linear map (the paper's ViT); "conv" replaces it by
    stride-2 3x3 convolutions down to the patch grid and a 1x1 projection (Xiao et al. 2021,
    "Early convolutions help transformers see better"), so a hand moving a pixel inside a
    16-px patch is seen by a non-linear filter before the tokens mix. Same tokens, same blocks."""

    def __init__(self, image=C.PROFILE_64, patch=8, dim=192, depth=6, heads=3, grip_logit=False, stem="patch"):
        super().__init__()
        self.config = {"arch": "vit_t", "image": image, "patch": patch, "dim": dim, "depth": depth, "heads": heads,
                       "grip_logit": grip_logit}
        if stem == "patch":
            self.patch = nn.Conv2d(C.VIT_IN_CHANNELS, dim, patch, stride=patch)
        elif stem == "conv":
            self.config["stem"] = "conv"
            if patch < 2 or patch & (patch - 1):
                raise ValueError(f"a conv stem needs a power-of-two patch, got {patch}")
            layers, c_in, c, n = [], C.VIT_IN_CHANNELS, dim // (patch // 2), patch
            while n > 1:
                layers += [nn.Conv2d(c_in, c, 3, stride=2, padding=1), nn.GELU()]
                c_in, c, n = c, c * 2, n // 2
            self.patch = nn.Sequential(*layers, nn.Conv2d(c_in, dim, 1))
        else:
            raise ValueError(f"unknown ViT stem {stem!r} (patch or conv)")
        n = (image // patch) ** 2
        self.cls = nn.Parameter(torch.zeros(1, 1, dim))
        self.pos = nn.Parameter(torch.randn(1, n + 1, dim) * 0.02)
        self.blocks = nn.Sequential(*[Block(dim, heads) for _ in range(depth)])
        self.norm = nn.LayerNorm(dim)
        self.head = nn.Linear(dim, C.ACTION_DIM)
        self.register_buffer("out_scale", torch.tensor([1.0, 1.0, 1.0, 0.5 if grip_logit else 1.0]), persistent=False)

    def raw(self, obs):
        # the patch embedding stays in fp32: under CPU bf16 autocast this stride = kernel conv
        # computed something else than in fp32 (patch output max 1.1 vs 2.9 on the same
        # weights), so a model trained that way failed in the fp32 ONNX export
        with torch.autocast("cpu", enabled=False):
            x = self.patch(obs.float()).flatten(2).transpose(1, 2)
        x = torch.cat([self.cls.expand(x.shape[0], -1, -1), x], dim=1) + self.pos
        x = self.norm(self.blocks(x))
        return self.head(x[:, 0])

    def forward(self, obs):
        return torch.tanh(self.raw(obs) * self.out_scale)


def make_vit(config=None, image=C.PROFILE_64):
    """A ViT-T from a checkpoint's `config` (checkpoints before it: today's defaults)."""
    c = dict(config or {})
    c.pop("arch", None)
    c.setdefault("image", image)
    return VitT(**c)


def n_params(m):
    return sum(p.numel() for p in m.parameters())


# ---------------------------------------------------------------------------------------------
# System 2, fast form (issue 19): no feature map at 64x64, FiLM conditioning on the sentence.
#
# The diffusers U-Net above spends most of its time in 32-channel convolutions at 64x64 and in
# cross-attention to a single 384-d token, which is a spatially constant bias. This network
# folds 2x2 pixels into channels (pixel-unshuffle) at the stem and unfolds them at the head
# (pixel-shuffle), conditions every residual block on the sentence and the timestep by a
# per-channel scale and shift (FiLM), and keeps one self-attention block at the coarsest level
# (8x8 tokens at 64 px) for scene-wide context. Same contract as the diffusers U-Net:
# sample [B,7,H,W], timestep [B], text [B,1,384] -> [B,2,H,W]. `models/bench_system2.py`
# measured it against the alternatives.
# ---------------------------------------------------------------------------------------------

import math


def timestep_features(t, dim=64):
    """Sinusoidal timestep features [B, dim] (t in [0, 1000))."""
    half = dim // 2
    freqs = torch.exp(-math.log(10000.0) * torch.arange(half, dtype=torch.float32) / half)
    a = t.float().view(-1, 1) * freqs.view(1, -1)
    return torch.cat([torch.sin(a), torch.cos(a)], dim=1)


class FilmRes(nn.Module):
    """GroupNorm-SiLU-conv, FiLM from the condition vector, GroupNorm-SiLU-conv, residual."""

    def __init__(self, cin, cout, cond_dim, groups=8):
        super().__init__()
        self.n1 = nn.GroupNorm(groups, cin)
        self.c1 = nn.Conv2d(cin, cout, 3, padding=1)
        self.n2 = nn.GroupNorm(groups, cout)
        self.film = nn.Linear(cond_dim, 2 * cout)
        self.c2 = nn.Conv2d(cout, cout, 3, padding=1)
        self.skip = nn.Conv2d(cin, cout, 1) if cin != cout else nn.Identity()
        nn.init.zeros_(self.c2.weight)
        nn.init.zeros_(self.c2.bias)

    def forward(self, x, cond):
        h = self.c1(nn.functional.silu(self.n1(x)))
        s, b = self.film(cond).unsqueeze(-1).unsqueeze(-1).chunk(2, dim=1)
        h = self.n2(h) * (1 + s) + b
        return self.skip(x) + self.c2(nn.functional.silu(h))


class SpatialAttention(nn.Module):
    """Self-attention over the H*W positions of a feature map (pre-norm, residual)."""

    def __init__(self, dim, heads, groups=8):
        super().__init__()
        self.heads = heads
        self.norm = nn.GroupNorm(groups, dim)
        self.qkv = nn.Conv2d(dim, 3 * dim, 1)
        self.proj = nn.Conv2d(dim, dim, 1)
        nn.init.zeros_(self.proj.weight)
        nn.init.zeros_(self.proj.bias)

    def forward(self, x):
        b, c, h, w = x.shape
        q, k, v = self.qkv(self.norm(x)).reshape(b, 3, self.heads, c // self.heads, h * w).unbind(1)
        att = torch.softmax(q.transpose(-2, -1) @ k * (c // self.heads) ** -0.5, dim=-1)  # [b, heads, hw, hw]
        o = (v @ att.transpose(-2, -1)).reshape(b, c, h, w)
        return x + self.proj(o)


class MotionUNet(nn.Module):
    """The fast System-2 U-Net. `widths` are the channels at the three levels below the stem
    (H/u, H/2u, H/4u for unshuffle factor u); `depth` residual blocks per level and side."""

    def __init__(self, widths=(64, 96, 160), unshuffle=2, depth=1, heads=4, cond_dim=256, attention=True):
        super().__init__()
        self.config = {"arch": "motion_unet", "widths": list(widths), "unshuffle": unshuffle, "depth": depth,
                       "heads": heads, "cond_dim": cond_dim, "attention": attention}
        u = unshuffle
        w1, w2, w3 = widths
        self.unshuffle = nn.PixelUnshuffle(u) if u > 1 else nn.Identity()
        self.stem = nn.Conv2d(C.UNET_IN_CHANNELS * u * u, w1, 3, padding=1)
        self.cond = nn.Sequential(nn.Linear(C.TEXT_EMBED_DIM + 64, cond_dim), nn.SiLU(), nn.Linear(cond_dim, cond_dim))
        self.down1 = nn.ModuleList([FilmRes(w1, w1, cond_dim) for _ in range(depth)])
        self.pool1 = nn.Conv2d(w1, w2, 3, stride=2, padding=1)
        self.down2 = nn.ModuleList([FilmRes(w2, w2, cond_dim) for _ in range(depth)])
        self.pool2 = nn.Conv2d(w2, w3, 3, stride=2, padding=1)
        self.mid1 = FilmRes(w3, w3, cond_dim)
        self.attn = SpatialAttention(w3, heads) if attention else nn.Identity()
        self.mid2 = FilmRes(w3, w3, cond_dim)
        self.up2 = nn.ModuleList([FilmRes(w3 + w2 if i == 0 else w2, w2, cond_dim) for i in range(depth)])
        self.up1 = nn.ModuleList([FilmRes(w2 + w1 if i == 0 else w1, w1, cond_dim) for i in range(depth)])
        self.out_norm = nn.GroupNorm(8, w1)
        self.out = nn.Conv2d(w1, C.UNET_OUT_CHANNELS * u * u, 3, padding=1)
        self.shuffle = nn.PixelShuffle(u) if u > 1 else nn.Identity()

    def forward(self, sample, timestep, text):
        cond = self.cond(torch.cat([text.reshape(text.shape[0], -1), timestep_features(timestep.expand(sample.shape[0]))], 1))
        cond = nn.functional.silu(cond)
        h1 = self.stem(self.unshuffle(sample))
        for b in self.down1:
            h1 = b(h1, cond)
        h2 = self.pool1(h1)
        for b in self.down2:
            h2 = b(h2, cond)
        h = self.pool2(h2)
        h = self.mid2(self.attn(self.mid1(h, cond)), cond)
        h = nn.functional.interpolate(h, scale_factor=2.0, mode="nearest")
        h = torch.cat([h, h2], 1)
        for b in self.up2:
            h = b(h, cond)
        h = nn.functional.interpolate(h, scale_factor=2.0, mode="nearest")
        h = torch.cat([h, h1], 1)
        for b in self.up1:
            h = b(h, cond)
        return self.shuffle(self.out(nn.functional.silu(self.out_norm(h))))


def make_system2(config=None, sample_size=C.PROFILE_64):
    """A System-2 network from a checkpoint's `arch` config; None is the diffusers U-Net."""
    if not config or config.get("arch", "diffusers_unet") == "diffusers_unet":
        return UnetContract(make_unet(sample_size))
    c = dict(config)
    c.pop("arch")
    return MotionUNet(**c)
