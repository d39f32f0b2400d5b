/* The firmware's main loop: the device on the board's timer and link (hal.h). */
#ifndef HYDROCLI_FIRMWARE_H
#define HYDROCLI_FIRMWARE_H

/* Run forever: read the link, tick on the absolute schedule, send the FIFO. */
void fw_run(void);

#endif
