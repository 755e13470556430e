"""A small ArduPilot DataFlash (.bin) writer for tests, from the documented format.

Each record: 0xA3 0x95, a message-type byte, then the payload packed little-endian
by the format string. FMT records (type 128: Type B, Length B, Name 4s, Format 16s,
Labels 64s) describe every type, FMT itself first. Format characters used here:
Q uint64, B uint8, I uint32, H uint16, h int16, f float, L int32 degE7 (DFReader
scales it by 1e-7), c int16 centi-units (scaled by 0.01), C uint16 centi-units.
"""

import struct

HEAD = b"\xa3\x95"
STRUCT = {"Q": "Q", "B": "B", "I": "I", "H": "H", "h": "h", "f": "f", "L": "i", "c": "h", "C": "H",
          "n": "4s", "N": "16s", "Z": "64s"}
SCALE = {"L": 1e7, "c": 100.0, "C": 100.0}

#: name -> (type id, format, labels): the ArduPilot messages the decoder maps
FORMATS = {
    "IMU": (130, "QBffffff", "TimeUS,I,GyrX,GyrY,GyrZ,AccX,AccY,AccZ"),
    "GPS": (131, "QBBIHBfLLffff", "TimeUS,I,Status,GMS,GWk,NSats,HDop,Lat,Lng,Alt,Spd,GCrs,VZ"),
    "ARSP": (132, "QBfff", "TimeUS,I,Airspeed,DiffPress,Temp"),
    "BARO": (133, "QBffff", "TimeUS,I,Alt,Press,Temp,CRt"),
    "MAG": (134, "QBhhh", "TimeUS,I,MagX,MagY,MagZ"),
    "ATT": (135, "QccccCC", "TimeUS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw"),
}


class DataFlashWriter:
    def __init__(self):
        self.buf = bytearray()
        self._fmt(128, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns")
        for name, (type_id, fmt, labels) in FORMATS.items():
            self._fmt(type_id, name, fmt, labels)

    @staticmethod
    def _length(fmt):
        return 3 + struct.calcsize("<" + "".join(STRUCT[c] for c in fmt))

    def _fmt(self, type_id, name, fmt, labels):
        payload = struct.pack("<BB4s16s64s", type_id, self._length(fmt), name.encode(), fmt.encode(),
                              labels.encode())
        self.buf += HEAD + bytes([128]) + payload

    def write(self, name, **values):
        type_id, fmt, labels = FORMATS[name]
        packed = []
        for char, label in zip(fmt, labels.split(",")):
            value = values[label]
            if char in SCALE:
                value = int(round(value * SCALE[char]))
            packed.append(value)
        self.buf += HEAD + bytes([type_id]) + struct.pack("<" + "".join(STRUCT[c] for c in fmt), *packed)

    def save(self, path):
        path.write_bytes(bytes(self.buf))
        return path
