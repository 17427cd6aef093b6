"""Neural networks of the DPM and DDM (tokenizer, point encoder, AdaLN-zero blocks, decoder, denoisers:
networks.py), the diffusion schedule and samplers (diffusion.py), the predictors that train and sample
them (predictors.py), one rollout call for every dynamics model (rollouts.py), and the network and
objective parts of the params (config.py).

Import from the modules: the package imports none of them, so params validation (config.py) loads no torch.
"""
