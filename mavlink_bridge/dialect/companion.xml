<?xml version="1.0"?>
<!--
  Project dialect of the companion service: ArduPilot's dialect (which includes
  common.xml) plus one message that carries a whole estimation snapshot.
  Regenerate the shipped Python with:  python3 -m mavlink_bridge.dialect.generate
-->
<mavlink>
  <include>upstream/ardupilotmega.xml</include>
  <enums>
    <enum name="COMPANION_SENSOR_STATE">
      <description>Health verdict of one sensor (companion.health_types.HealthState).</description>
      <entry value="0" name="COMPANION_SENSOR_STATE_UNKNOWN">
        <description>No data seen yet.</description>
      </entry>
      <entry value="1" name="COMPANION_SENSOR_STATE_OK">
        <description>Healthy.</description>
      </entry>
      <entry value="2" name="COMPANION_SENSOR_STATE_SUSPECT">
        <description>A check is failing; still used.</description>
      </entry>
      <entry value="3" name="COMPANION_SENSOR_STATE_FAILED">
        <description>Declared failed; estimators no longer use it.</description>
      </entry>
      <entry value="4" name="COMPANION_SENSOR_STATE_RECOVERING">
        <description>Checks pass again; not yet trusted.</description>
      </entry>
      <entry value="5" name="COMPANION_SENSOR_STATE_ABSENT">
        <description>The vehicle does not have this sensor (no data, or all-zero fields): never failed.</description>
      </entry>
    </enum>
  </enums>
  <messages>
    <message id="42900" name="COMPANION_SNAPSHOT">
      <description>One output epoch of the companion service: every channel value plus the per-sensor health. A snapshot with more channels than fit in values[] is sent as page_count messages with the same time_boot_ms. What values[i] means is the channel list of the service (Zenoh key companion/SYSID/status, or docs/service.md); layout_crc identifies that list.</description>
      <field type="uint32_t" name="time_boot_ms" units="ms">Autopilot time of the snapshot.</field>
      <field type="uint32_t" name="layout_crc">CRC-32 (zlib) of the channel names in registry order, joined with newlines.</field>
      <field type="uint32_t" name="health_bitmask">Two bits per sensor i (order imu, accel, gyro, mag, gps, airspeed, baro, ahrs) at bits 2i, 2i+1: 0 ok, unknown or absent, 1 suspect, 2 failed, 3 recovering (the health_bitmask channel; absent sensors are in health_absent_mask).</field>
      <field type="uint16_t" name="first_channel">Channel index of values[0].</field>
      <field type="uint8_t" name="page">Index of this message within the snapshot.</field>
      <field type="uint8_t" name="page_count">Number of messages making up the snapshot.</field>
      <field type="uint8_t" name="count">Number of valid entries in values[].</field>
      <field type="uint8_t[8]" name="sensor_state" enum="COMPANION_SENSOR_STATE">Health state per sensor, in bitmask order.</field>
      <field type="uint8_t[8]" name="sensor_confidence" units="%">Confidence per sensor, in bitmask order.</field>
      <field type="float[40]" name="values">Channel values in SI units (rad, m/s, s, Hz ...); NaN: not available.</field>
    </message>
  </messages>
</mavlink>
