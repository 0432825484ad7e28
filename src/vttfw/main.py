"""Boot entry of a module or the master: ``import vttfw.main`` from the board's ``main.py``.

Reads ``vtt.json`` (settings; ``role`` is "member" or "master") and, for a
member, the robot key from ``vtt.key``; both are written by
``vtt firmware deploy``.
"""

from vttfw.hw import JsonFile, MasterBoard, MemberBoard

SETTINGS_FILE = "vtt.json"
KEY_FILE = "vtt.key"


def main():
    settings = JsonFile(SETTINGS_FILE).load()
    if settings.get("role") == "master":
        from vttfw.master import MasterFirmware

        MasterFirmware(MasterBoard()).run()
        return
    from vttfw.member import MemberFirmware

    board = MemberBoard(config_path=SETTINGS_FILE)
    try:  # whatever fails (a missing key, bad settings, the loop), the motor ends stopped
        with open(KEY_FILE, "rb") as f:
            key = f.read()
        MemberFirmware(board, key, settings).run()
    finally:
        board.motor.set(0.0)


main()
