"""Seams shared by the emulator, the FUME agent and the tools.

- :mod:`fume_hil.bus`: every process opens its CAN bus from one channel spec string.
- :mod:`fume_hil.j1939`: identifier layout, not-available conventions and the transport protocol.
- :mod:`fume_hil.streams`: the truth/estimate sample contract, over zenoh and into JSON Lines.
- :mod:`fume_hil.viz`: the shared Rerun command-line contract and batched logging.
"""
