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
    def __init__(self, image=C.PROFILE_64, patch=8, dim=192, depth=6, heads=3):
        super().__init__()
        self.patch = nn.Conv2d(C.VIT_IN_CHANNELS, dim, patch, stride=patch)
        n = (image // patch) ** 2
        self.cls = nn.Parameter(torch.zeros(1, 1, dim))
        self.pos = nn.Parameter(torch.randn(1, n + 1, dim) * 0.02)
        self.blocks = nn.Sequential(*[Block(dim, heads) for _ in range(depth)])
        self.norm = nn.LayerNorm(dim)
        self.head = nn.Linear(dim, C.ACTION_DIM)

    def forward(self, obs):
        # the patch embedding stays in fp32: under CPU bf16 autocast this stride = kernel conv
        # computed something else than in fp32 (patch output max 1.1 vs 2.9 on the same
        # weights), so a model trained that way failed in the fp32 ONNX export
        with torch.autocast("cpu", enabled=False):
            x = self.patch(obs.float()).flatten(2).transpose(1, 2)
        x = torch.cat([self.cls.expand(x.shape[0], -1, -1), x], dim=1) + self.pos
        x = self.norm(self.blocks(x))
        return torch.tanh(self.head(x[:, 0]))


def n_params(m):
    return sum(p.numel() for p in m.parameters())
