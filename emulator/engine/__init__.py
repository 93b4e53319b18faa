"""Engine in the loop: the emulator as the rest of the vehicle around an external engine on a dynamometer.

``split`` cuts a bus profile between the engine ECU and the rest of the truck, ``link`` is the
emulator's side of the loop (engine data in, absorber commands out, timing and safety), and
``absorber``, ``ecu`` and ``commands`` make ``fume-engine``: an engine ECU on an emulated dynamometer as
a process of its own, which a real engine and dyno replace without changes to the emulator.
"""
