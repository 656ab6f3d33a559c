"""A stand-in for RoboCasa (tests only): `robocasa.utils.gym_utils` registers the 24 GR-1 tabletop ids."""
