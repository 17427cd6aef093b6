"""The model kinds, one module each (registry.py lists them): how a kind's network is sized from its
params section and built, how it is wrapped for training and inference, and which data it trains on.

    config.py        the kinds' params sections (DPMParams, DDMParams, GNNParams, TemplateFitParams)
    dpm.py           the Diffusion Perception Model and its regression ablation (fused cloud -> mesh)
    ddm.py           the Diffusion Dynamics Model and its regression ablation (history + actions -> meshes)
    gnn.py           the particle-GNN dynamics baseline (baselines/gnn.py)
    template_fit.py  the template-fit perception baseline (baselines/template_fit.py)

Every kind module has the same functions: net_config(params) -> the JSON-able sizes saved with a model;
build_net(cfg, template, stats) -> its network (from torch's global RNG: train/saved.make_net seeds it);
make_predictor(net, stats, saved, params=None, template=None) -> the network wrapped for training and
inference, from a saved model's config (train/saved.model_config; params and the template given when it is
to be trained, for training-only options); training_data(params, data_dir, template,
hand_radius_m) -> the train / validation / test datasets; and STATS, its normalisation statistics' class.
A perception predictor has predict(points, samples, generator, ...); a dynamics predictor has history,
future, variant, predict(history, grasp, actions, ...) and rollout(history, grasp, actions, ...).

The package imports none of its modules: params validation reads config.py alone.
"""
