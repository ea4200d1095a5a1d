"""How to install what a module of an optional extra needs: one message per extra."""

#: What :mod:`hmenv.torch` and :mod:`hmenv.amortized` say when torch is not installed.
TORCH = (
    "needs torch, the optional 'torch' extra: pip install -e '.[torch]' in a checkout (or "
    "pip install 'hmenv[torch]'), which pins the CPU build torch==2.13.0; the 'rl' extra "
    "includes it"
)
