"""Stage 2 (App. E-b, Table VII; docs/design.md §10): the geometry-aware VLA, in the layout of the authors' release.

    backbone.py      Qwen2.5-VL (transformers' ``Qwen2_5_VLModel``), image processing without torchvision
    tokenizer.py     the tiny local BPE (CPU default) or the local model directory's tokenizer; chat prompts
    bridge.py        bridge tokens, the bridge spec read off a stage-1 tokenizer, code targets, bridge heads
    action_head.py   the GR00T-N1.5-style flow-matching DiT
    model.py         ``GalaVLA``: the released module names, save_pretrained / load_pretrained
    module.py        ``VLAModule``: the stage-2 LightningModule and its batch contract

Imported lazily by the Hydra configs (conf/model/vla.yaml); needs ``transformers`` and ``tokenizers``.
"""
