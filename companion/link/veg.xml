<?xml version="1.0"?>
<!--
  Veg project dialect.

  Message ids 53000-53099 and command ids 53000-53099 are Veg's. They were chosen because no
  dialect bundled with pymavlink uses them (bundled ids above 10000: uAvionix 10001-10008,
  loweheiser 10151, ardupilotmega 11000-11060, common 12900-12920, test 17000,
  python_array_test 17150-17158, icarous 42000-42001, cubepilot 50001-50005,
  csAirLink 52000-52001, storm32 60000-60047), and they sit between the blocks that the
  MAVLink project lists for cubepilot (50000-50099), csAirLink (52000-52099) and
  storm32 (60000-60049). `veg dialect ids` re-checks this against the installed pymavlink.

  Generated at build time into Python (companion/link/generated/) and C
  (fc_firmware/generated/mavlink/) with pymavlink's mavgen, wire protocol 2.0.
  Never edit the generated files; edit this one.
-->
<mavlink>
  <include>common.xml</include>
  <version>1</version>
  <dialect>53</dialect>
  <enums>
    <enum name="VEG_OBJECT_CLASS">
      <description>Object classes that Veg's onboard detector reports (COCO names).</description>
      <entry value="0" name="VEG_OBJECT_CLASS_PERSON"><description>person</description></entry>
      <entry value="1" name="VEG_OBJECT_CLASS_CAR"><description>car</description></entry>
      <entry value="2" name="VEG_OBJECT_CLASS_BACKPACK"><description>backpack</description></entry>
      <entry value="3" name="VEG_OBJECT_CLASS_CELL_PHONE"><description>cell phone</description></entry>
    </enum>
    <enum name="VEG_FDI_STATE">
      <description>State of the fault detection and identification (FDI) monitor.</description>
      <entry value="0" name="VEG_FDI_STATE_NOMINAL"><description>No fault: residuals within bounds.</description></entry>
      <entry value="1" name="VEG_FDI_STATE_SUSPECT"><description>Test statistic rising, not yet confirmed.</description></entry>
      <entry value="2" name="VEG_FDI_STATE_CONFIRMED"><description>Fault confirmed (FDI_flag set); emergency handling started.</description></entry>
      <entry value="3" name="VEG_FDI_STATE_DEGRADED"><description>Monitor running on reduced signals (e.g. no ESC telemetry).</description></entry>
    </enum>
    <enum name="VEG_FDI_DETECTOR">
      <description>Which detector produced an FDI status.</description>
      <entry value="0" name="VEG_FDI_DETECTOR_MODEL"><description>Model-based residual test (default).</description></entry>
      <entry value="1" name="VEG_FDI_DETECTOR_THRESHOLD"><description>The paper's threshold rule (baseline).</description></entry>
    </enum>
    <enum name="MAV_CMD">
      <entry value="53000" name="VEG_CMD_DO_MOTOR_LOSS" hasLocation="false" isDestination="false">
        <description>FDI emergency: switch the flight controller into motor-loss mode for one motor.</description>
        <param index="1" label="Motor" minValue="0" maxValue="3" increment="1">Motor index (0-based, X-frame order of the firmware mixer).</param>
        <param index="2" label="Thrust" units="%" minValue="0" maxValue="100">Estimated thrust left on that motor, percent of nominal (0: total loss).</param>
        <param index="3" reserved="true" default="NaN"/>
        <param index="4" reserved="true" default="NaN"/>
        <param index="5" reserved="true" default="NaN"/>
        <param index="6" reserved="true" default="NaN"/>
        <param index="7" reserved="true" default="NaN"/>
      </entry>
    </enum>
  </enums>
  <messages>
    <!-- ESC_STATUS is a common.xml message upstream, but the common.xml bundled with pymavlink
         2.4.50 lacks it (and ESC_INFO). It is restored here with the upstream id and fields,
         so its CRC_EXTRA matches what QGroundControl and MAVSDK expect. -->
    <message id="291" name="ESC_STATUS">
      <description>ESC information for higher rate streaming (upstream common.xml definition).</description>
      <field type="uint8_t" name="index">Index of the first ESC in this message.</field>
      <field type="uint64_t" name="time_usec" units="us">Timestamp (time since system boot).</field>
      <field type="int32_t[4]" name="rpm" units="rpm">Reported motor RPM from each ESC (negative for reverse rotation).</field>
      <field type="float[4]" name="voltage" units="V">Voltage measured from each ESC.</field>
      <field type="float[4]" name="current" units="A">Current measured from each ESC.</field>
    </message>
    <message id="53000" name="VEG_DETECTION">
      <description>One object detection from the onboard camera, with its tracker id and estimated position.</description>
      <field type="uint64_t" name="time_usec" units="us">Frame timestamp (flight-controller time via TIMESYNC).</field>
      <field type="uint32_t" name="frame_number">Camera frame counter.</field>
      <field type="uint8_t" name="object_class" enum="VEG_OBJECT_CLASS">Detected class.</field>
      <field type="uint16_t" name="track_id">Tracker id, stable across frames (0: untracked).</field>
      <field type="float" name="confidence">Detector confidence, 0..1.</field>
      <field type="float" name="bbox_x">Box left edge, fraction of image width.</field>
      <field type="float" name="bbox_y">Box top edge, fraction of image height.</field>
      <field type="float" name="bbox_w">Box width, fraction of image width.</field>
      <field type="float" name="bbox_h">Box height, fraction of image height.</field>
      <field type="float" name="x" units="m">Estimated position north in the local NED frame (NaN if unknown).</field>
      <field type="float" name="y" units="m">Estimated position east in the local NED frame (NaN if unknown).</field>
      <field type="float" name="z" units="m">Estimated position down in the local NED frame (NaN if unknown).</field>
    </message>
    <message id="53001" name="VEG_FACE_MATCH">
      <description>Face recognition result for a face found inside a person detection.</description>
      <field type="uint64_t" name="time_usec" units="us">Frame timestamp (flight-controller time via TIMESYNC).</field>
      <field type="uint32_t" name="frame_number">Camera frame counter.</field>
      <field type="int16_t" name="enrolled_id">Id of the matched enrolled person, -1 if rejected as unknown.</field>
      <field type="char[16]" name="name">Name of the matched person (empty if unknown).</field>
      <field type="float" name="confidence">Match confidence, 0..1.</field>
      <field type="float" name="mahalanobis_distance">Mahalanobis distance to the matched class in eigenface space.</field>
      <field type="uint16_t" name="track_id">Tracker id of the person detection that holds the face.</field>
      <field type="uint8_t" name="on_watch_list">1 if the matched person is on the mission's watch list.</field>
    </message>
    <message id="53002" name="VEG_FDI_STATUS">
      <description>Rotor fault detection and identification status.</description>
      <field type="uint64_t" name="time_usec" units="us">Time of the sample the status is for (flight-controller time).</field>
      <field type="uint8_t" name="state" enum="VEG_FDI_STATE">Monitor state; CONFIRMED is the FDI flag.</field>
      <field type="uint8_t" name="detector" enum="VEG_FDI_DETECTOR">Detector that produced this status.</field>
      <field type="int8_t" name="motor">Identified motor (0-based), -1 if none.</field>
      <field type="float" name="thrust_loss">Estimated thrust-loss fraction of that motor, 0 (healthy) .. 1 (total loss).</field>
      <field type="float[4]" name="residuals">Per-motor normalised residuals.</field>
      <field type="float" name="test_statistic">Value of the statistical test (e.g. CUSUM) that is compared with the threshold.</field>
      <field type="float" name="threshold">Threshold of the statistical test.</field>
      <field type="float" name="confidence">Confidence in the identification, 0..1.</field>
      <field type="float" name="detection_delay" units="s">Time from the first suspect sample to confirmation (NaN if not confirmed).</field>
    </message>
  </messages>
</mavlink>
