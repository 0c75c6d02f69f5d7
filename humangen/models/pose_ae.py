"""The report's three pose models, with the sizes its code used (the report's text misstates them).

- `ae_large`: D -> 1024 -> 64, decoder 64 -> 1024 -> D.
- `ae_small`: D -> 256 -> 256 -> 256 -> 256 -> 4, decoder 4 -> 256 x4 -> D.
- `vae`: D -> 256 x4, linear mu and log-variance heads -> 8, decoder 8 -> 256 x4 -> D.

Every encoder Linear is followed by a GELU, the autoencoders' latent layer included (so their latent codes are
GELU outputs, bounded below by about -0.17); the decoders put a GELU after every layer but the last, which is a
plain Linear back to D. The VAE's heads are plain Linears. All GELUs are the exact (erf) form, as in the report's
code (nn.GELU()).

Loss: MSE summed over batch and features; the VAE adds KLD = -0.5 * sum(1 + logvar - mu^2 - exp(logvar)) with
weight 1. Training (humangen.training.pose) is the report's: Adam, no weight decay, no scheduler, the last epoch's
model kept; its hyperparameters are the paper profile's (notebooks/profiles/paper.yaml).
"""
from __future__ import annotations

import torch
from torch import nn

def _check_dims(input_dim, hidden, latent_dim):
    for what, v in [("input_dim", input_dim), ("latent_dim", latent_dim), *[("hidden", h) for h in hidden]]:
        if isinstance(v, bool) or not isinstance(v, int) or v <= 0:
            raise ValueError(f"{what} must be a positive int, got {v!r}")


def _mlp(sizes: list[int], gelu_last: bool) -> nn.Sequential:
    """Linear layers through `sizes`, a GELU after each one (after the last only if gelu_last)."""
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(nn.Linear(a, b))
        if gelu_last or i < len(sizes) - 2:
            layers.append(nn.GELU())
    return nn.Sequential(*layers)


def _set_dims(model: nn.Module, input_dim: int, hidden, latent_dim: int) -> tuple[int, ...]:
    hidden = tuple(hidden)
    _check_dims(input_dim, hidden, latent_dim)
    model.input_dim, model.hidden, model.latent_dim = input_dim, hidden, latent_dim
    return hidden


def _decoder(model: nn.Module) -> nn.Sequential:
    # built after the encoder (and heads) by each model: the seeded init draws in creation order
    return _mlp([model.latent_dim, *reversed(model.hidden), model.input_dim], gelu_last=False)


class PoseAE(nn.Module):
    """Deterministic autoencoder of single poses."""

    variational = False

    def __init__(self, *, input_dim: int, hidden: tuple[int, ...], latent_dim: int):
        super().__init__()
        hidden = _set_dims(self, input_dim, hidden, latent_dim)
        self.encoder = _mlp([input_dim, *hidden, latent_dim], gelu_last=True)
        self.decoder = _decoder(self)

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        return self.encoder(x)  # (B, D) -> (B, L)

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        return self.decoder(z)  # (B, L) -> (B, D)

    def forward(self, x: torch.Tensor, eps: torch.Tensor | None = None) -> dict:
        # eps is accepted (and ignored) so a training loop can call every model the same way.
        z = self.encode(x)
        return {"recon": self.decode(z), "mu": z, "logvar": None}

    def loss(self, x: torch.Tensor, out: dict) -> dict:
        mse = torch.sum((out["recon"] - x) ** 2)
        kld = torch.zeros((), dtype=mse.dtype, device=mse.device)
        return {"total": mse, "mse": mse, "kld": kld}


class PoseVAE(nn.Module):
    """Variational autoencoder: samples z = mu + eps * exp(logvar / 2) in training, uses mu in eval and encode."""

    variational = True

    def __init__(self, *, input_dim: int, hidden: tuple[int, ...], latent_dim: int):
        super().__init__()
        hidden = _set_dims(self, input_dim, hidden, latent_dim)
        self.encoder = _mlp([input_dim, *hidden], gelu_last=True)
        self.fc_mu = nn.Linear(hidden[-1], latent_dim)
        self.fc_logvar = nn.Linear(hidden[-1], latent_dim)
        self.decoder = _decoder(self)

    def encode_stats(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h = self.encoder(x)  # (B, H)
        return self.fc_mu(h), self.fc_logvar(h)  # (B, L) each

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        return self.encode_stats(x)[0]

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        return self.decoder(z)

    def forward(self, x: torch.Tensor, eps: torch.Tensor | None = None) -> dict:
        """eps: (B, L) standard-normal noise for the sample; drawn here when None (training mode only)."""
        mu, logvar = self.encode_stats(x)
        if self.training:
            if eps is None:
                eps = torch.randn_like(mu)
            z = mu + eps * torch.exp(0.5 * logvar)
        else:
            z = mu
        return {"recon": self.decode(z), "mu": mu, "logvar": logvar}

    def loss(self, x: torch.Tensor, out: dict) -> dict:
        mu, logvar = out["mu"], out["logvar"]
        mse = torch.sum((out["recon"] - x) ** 2)
        kld = -0.5 * torch.sum(1 + logvar - mu.pow(2) - logvar.exp())
        return {"total": mse + kld, "mse": mse, "kld": kld}


def ae_large(*, input_dim: int) -> PoseAE:
    return PoseAE(input_dim=input_dim, hidden=(1024,), latent_dim=64)


def ae_small(*, input_dim: int) -> PoseAE:
    return PoseAE(input_dim=input_dim, hidden=(256, 256, 256, 256), latent_dim=4)


def vae(*, input_dim: int) -> PoseVAE:
    return PoseVAE(input_dim=input_dim, hidden=(256, 256, 256, 256), latent_dim=8)


MODELS = {"ae_large": ae_large, "ae_small": ae_small, "vae": vae}


def build_model(name: str, input_dim: int) -> nn.Module:
    """A freshly initialised model (PyTorch's default init, from the global RNG) for D = input_dim features."""
    if name not in MODELS:
        raise ValueError(f"unknown model {name!r}; known: {sorted(MODELS)}")
    return MODELS[name](input_dim=input_dim)


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters() if p.requires_grad)
