"""Where the train stages put each model of a garment (under models/), named by its role in the study.

`{g}` is the garment. Evaluate, plan, deploy and the CLI's input checks all read these tables.
"""
PERCEPTION = {"dpm": "dpm/{g}-diffusion", "transformer": "dpm/{g}-regression", "template_fit": "template_fit/{g}"}
DYNAMICS = {"ddm": "ddm/{g}-diffusion", "transformer": "ddm/{g}-regression", "gnn": "gnn/{g}"}
