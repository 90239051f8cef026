"""The per-frame tracker of Baak et al. (ICCV 2011), one module per stage (SPEC "Per frame")."""
