"""Built-in rig configurations (data only): ``load_rig("virtual")`` reads ``virtual.toml``."""
