// hapticli_bno055: BNO055 fusion samples at 100 Hz from an Arduino Due to the host over SerialUSB.
//
// Frame layout: see the module docstring of hapticli/hardware/bno055_frame.py (the one definition).
// In short: 33 payload bytes, little-endian
//   u16 sequence, u32 micros(), int16 quaternion w x y z, int16 linear acceleration x y z,
//   int16 gravity x y z, int16 gyro x y z, u8 CALIB_STAT,
// then CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, xorout 0) of those 33 bytes as u16
// little-endian; the 35 bytes are COBS-encoded and followed by one 0x00 delimiter (37 bytes on the wire).
//
// Board: Arduino Due, native USB port (SerialUSB). Libraries: Adafruit BNO055, Adafruit Unified Sensor,
// Adafruit BusIO. The BNO055 sits on the Due's SDA/SCL (pins 20/21) at I2C address 0x28.
// The Adafruit library sets the chip up (NDOF fusion mode, external crystal); the registers are then read
// in two I2C bursts, so that quaternion, linear acceleration and gravity come from one fusion update.

#include <Wire.h>
#include <Adafruit_Sensor.h>
#include <Adafruit_BNO055.h>

static const uint8_t BNO_ADDRESS = 0x28;
static const uint8_t REG_GYRO = 0x14;       // gyro x,y,z            (6 bytes)
static const uint8_t REG_QUATERNION = 0x20; // quat w,x,y,z, linear acceleration x,y,z, gravity x,y,z (20 bytes)
static const uint8_t REG_CALIB_STAT = 0x35; // sys<<6 | gyro<<4 | accel<<2 | mag
static const uint32_t PERIOD_US = 10000;    // 100 Hz, the NDOF fusion output rate

static const uint8_t PAYLOAD_LEN = 33;
static const uint8_t FRAME_LEN = PAYLOAD_LEN + 2;   // + CRC-16
static const uint8_t ENCODED_LEN = FRAME_LEN + 1;   // COBS overhead for fewer than 254 bytes

Adafruit_BNO055 bno(55, BNO_ADDRESS, &Wire);
uint16_t sequence = 0;
uint32_t next_us = 0;

uint16_t crc16_ccitt_false(const uint8_t *data, uint8_t len) {
  uint16_t crc = 0xFFFF;
  for (uint8_t i = 0; i < len; i++) {
    crc ^= (uint16_t)data[i] << 8;
    for (uint8_t bit = 0; bit < 8; bit++) {
      crc = (crc & 0x8000) ? (uint16_t)((crc << 1) ^ 0x1021) : (uint16_t)(crc << 1);
    }
  }
  return crc;
}

// COBS: out receives len + 1 bytes, none of them 0x00 (len < 254).
uint8_t cobs_encode(const uint8_t *in, uint8_t len, uint8_t *out) {
  uint8_t code_at = 0, code = 1, o = 1;
  for (uint8_t i = 0; i < len; i++) {
    if (in[i] == 0) {
      out[code_at] = code;
      code_at = o++;
      code = 1;
    } else {
      out[o++] = in[i];
      code++;
    }
  }
  out[code_at] = code;
  return o;
}

bool read_registers(uint8_t reg, uint8_t *buffer, uint8_t len) {
  Wire.beginTransmission(BNO_ADDRESS);
  Wire.write(reg);
  if (Wire.endTransmission() != 0) return false;
  if (Wire.requestFrom(BNO_ADDRESS, len) != len) return false;
  for (uint8_t i = 0; i < len; i++) buffer[i] = Wire.read();
  return true;
}

void put_u16(uint8_t *p, uint16_t v) { p[0] = v & 0xFF; p[1] = v >> 8; }

void put_u32(uint8_t *p, uint32_t v) {
  for (uint8_t i = 0; i < 4; i++) p[i] = (v >> (8 * i)) & 0xFF;
}

void setup() {
  SerialUSB.begin(1000000);  // native USB: the rate is nominal
  while (!bno.begin(OPERATION_MODE_NDOF)) {
    delay(500);  // no chip on the bus yet: keep trying, the host sees no frames meanwhile
  }
  bno.setExtCrystalUse(true);
  next_us = micros();
}

void loop() {
  if ((int32_t)(micros() - next_us) < 0) return;
  uint32_t stamp = micros();
  next_us += PERIOD_US;

  uint8_t frame[FRAME_LEN];
  put_u16(frame + 0, sequence);
  put_u32(frame + 2, stamp);
  // BNO055 registers are little-endian int16, as in the frame: copy them byte for byte.
  bool ok = read_registers(REG_QUATERNION, frame + 6, 20)   // quaternion, linear acceleration, gravity
            && read_registers(REG_GYRO, frame + 26, 6)      // gyro
            && read_registers(REG_CALIB_STAT, frame + 32, 1);
  sequence++;  // a failed I2C read uses up its number: the host counts it as a lost frame
  if (!ok) return;
  put_u16(frame + PAYLOAD_LEN, crc16_ccitt_false(frame, PAYLOAD_LEN));

  uint8_t wire[ENCODED_LEN + 1];
  uint8_t n = cobs_encode(frame, FRAME_LEN, wire);
  wire[n++] = 0x00;
  if (SerialUSB) {  // a host has the port open (DTR): otherwise the frame is dropped, not queued
    SerialUSB.write(wire, n);
  }
}
