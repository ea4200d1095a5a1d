"""How to install what a module of an optional extra needs: one message per extra."""

#: What the RL agents (:mod:`hmenv.agents.rl`) say when stable-baselines3 or torch is missing.
RL = (
    "the RL agents need stable-baselines3 and torch, the optional 'rl' extra: "
    "pip install -e '.[rl]' in a checkout (or pip install 'hmenv[rl]'), which pins the CPU "
    "build torch==2.13.0; with a GPU, first install the CUDA build of torch 2.13.0 by "
    "PyTorch's instructions"
)

#: What :mod:`hmenv.torch` and :mod:`hmenv.amortized` say when torch is not installed.
TORCH = (
    "needs torch, the optional 'torch' extra: pip install -e '.[torch]' in a checkout (or "
    "pip install 'hmenv[torch]'), which pins the CPU build torch==2.13.0; the 'rl' extra "
    "includes it"
)
