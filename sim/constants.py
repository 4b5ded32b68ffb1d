"""Physical constants (SI). Values as used by Basilisk/BSK-RL where it matters for agreement."""

MU_EARTH_M3_S2 = 3.986004418e14  # WGS-84 gravitational parameter (Vallado, Table D-1)
R_EARTH_M = 6378.1366e3  # BSK-RL places targets and stations on this sphere
J2_EARTH = 1.0826267e-3  # (Vallado, Table D-1)
OMEGA_EARTH_RAD_S = 7.292115146706979e-5  # sidereal rotation rate (Vallado Eq. 3-40)
SECONDS_PER_DAY = 86400.0
