"""A VQ-VAE pose model (van den Oord, Vinyals and Kavukcuoglu 2017, "Neural Discrete Representation Learning"): the
follow-up the 2020 report suggests (claim c24: a VQ-VAE "might allow learning the human motion without
overfitting"), built beside the report's three models so that theirs stay as they were trained.

- encoder: D -> 256 x4 (GELU after each) -> latent_dim (plain Linear), the VAE's body and latent size;
- a codebook of `codes` vectors of latent_dim; the encoder's output z_e is replaced by its nearest code z_q;
- decoder: latent_dim -> 256 x4 -> D, as the VAE's.

Training passes the decoder's gradient straight through the quantiser (z_e + sg[z_q - z_e]); the loss is the
reconstruction (MSE summed over batch and features, as the report's models) + beta ||z_e - sg[z_q]||^2 (the
commitment: keeps the encoder near its codes, summed like the MSE). The codes move by exponential moving averages
of the encoder outputs they are nearest to (the paper's appendix A.1 variant of its codebook loss), and a code no
pose chose in an epoch restarts at a random training pose's encoding (humangen.training.vqvae): with the codebook
loss of the paper's main text, a first try on the CMU poses used 3 of 512 codes.

`encode` gives the quantised code, so the report's latent in-painting (humangen.fills.LatentFill: interpolate the
two keyframes' codes, decode) interpolates between two codebook vectors and decodes the path as it is, without
snapping it to the codebook (snapping would hold one pose, then jump).
"""
from __future__ import annotations

import torch
from torch import nn

from .pose_ae import _decoder, _mlp, _set_dims


class PoseVQVAE(nn.Module):
    variational = False

    def __init__(self, *, input_dim: int, hidden: tuple[int, ...] = (256, 256, 256, 256), latent_dim: int = 8,
                 codes: int = 512, beta: float = 0.25):
        super().__init__()
        if int(codes) < 2:
            raise ValueError(f"a VQ-VAE needs at least 2 codes, got codes={codes}")
        if not 0 <= float(beta) < 1e3:
            raise ValueError(f"the commitment weight beta must lie in [0, 1000), got {beta}")
        hidden = _set_dims(self, input_dim, hidden, latent_dim)
        self.encoder = nn.Sequential(*_mlp([input_dim, *hidden], gelu_last=True), nn.Linear(hidden[-1], latent_dim))
        self.decoder = _decoder(self)
        self.codes, self.beta = int(codes), float(beta)
        # moved by the training's moving averages, not by the optimiser: buffers, saved with the weights
        self.register_buffer("codebook", torch.zeros(self.codes, latent_dim))
        self.register_buffer("ema_count", torch.ones(self.codes))
        self.register_buffer("ema_sum", torch.zeros(self.codes, latent_dim))

    def nearest(self, z_e: torch.Tensor) -> torch.Tensor:
        """(N,) index of each row's nearest code (Euclidean)."""
        return torch.cdist(z_e, self.codebook).argmin(dim=1)

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        return self.codebook[self.nearest(self.encoder(x))]

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        return self.decoder(z)

    def forward(self, x: torch.Tensor, eps: torch.Tensor | None = None) -> dict:
        z_e = self.encoder(x)
        idx = self.nearest(z_e)
        z_q = self.codebook[idx]
        recon = self.decoder(z_e + (z_q - z_e).detach())  # straight-through: the decoder's gradient reaches z_e
        return {"recon": recon, "z_e": z_e, "z_q": z_q, "idx": idx}

    def loss(self, x: torch.Tensor, out: dict) -> dict:
        mse = torch.sum((out["recon"] - x) ** 2)
        commit = torch.sum((out["z_e"] - out["z_q"].detach()) ** 2)
        return {"total": mse + self.beta * commit, "mse": mse, "commit": commit}

    @torch.no_grad()
    def set_codes(self, which: torch.Tensor, z: torch.Tensor) -> None:
        """Codes `which` (K',) restart at z (K', latent_dim), their averages with them (a count of one)."""
        self.codebook[which] = z
        self.ema_sum[which] = z
        self.ema_count[which] = 1.0

    @torch.no_grad()
    def ema_update(self, z_e: torch.Tensor, idx: torch.Tensor, decay: float, eps: float = 1e-5) -> None:
        """Move each code toward the mean of the encoder outputs z_e (N, latent_dim) that chose it (idx (N,))."""
        onehot = torch.nn.functional.one_hot(idx, self.codes).to(z_e.dtype)  # (N, K)
        self.ema_count.mul_(decay).add_(onehot.sum(0), alpha=1 - decay)
        self.ema_sum.mul_(decay).add_(onehot.T @ z_e, alpha=1 - decay)
        n = self.ema_count.sum()
        count = (self.ema_count + eps) / (n + self.codes * eps) * n  # Laplace smoothing: no division by zero
        self.codebook.copy_(self.ema_sum / count[:, None])
