"""Simulated perception: segmented multi-view depth of a cloth state, fused into an augmented point cloud.

    cameras.py    Intrinsics (d435 / l515 presets), look_at, randomised rig poses, calibration error
    raycast.py    open3d ray casting of the cloth and the rigid scene (depth, cloth mask, visibility)
    sensor.py     the depth sensor model (noise, dropout, quantisation)
    fusion.py     back-projection, fusion, voxel grid and the training augmentation (augment_points)
    occluders.py  the arm-like external occluder
    stage.py      the fuse stage; ingest.py real captures; figure.py the fuse example figure

Import from the modules (`from uniclothdiff.perception.fusion import augment_points`): the package
imports none of them, so the serving path (fusion, ingest) does not load the ray caster or the simulator.
"""
