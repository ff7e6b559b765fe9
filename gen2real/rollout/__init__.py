"""Stage 9: the trained policy executed on a UR5e with the hand on its flange.

* :mod:`.interfaces`: what an arm and a hand backend do (the sim twin and the real drivers alike).
* :mod:`.twin`: the sim twin, the arm + hand + table + object world in MuJoCo, and its backends.
* :mod:`.safety`: the layer every command passes, on every backend.
* :mod:`.ur`, :mod:`.inspire`: the real drivers (ur-rtde, Modbus).
* :mod:`.loop`: the closed loop (policy at its rate, IK + safety at the servo's 500 Hz).
"""
