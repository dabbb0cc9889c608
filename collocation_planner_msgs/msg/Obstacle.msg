# A circular obstacle, optionally moving with constant velocity.
string id                         # e.g. "obstacles/3" (marker ns/id); empty = by index
float64 x                         # [m] centre at header stamp
float64 y                         # [m]
float64 radius                    # [m] > 0
float64 vx                        # [m/s] velocity, 0 = static
float64 vy                        # [m/s]
